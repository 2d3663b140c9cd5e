//! ONNX graph → `model.json`: walks the chain from the observation input to the action output.
//!
//! Batch 1, one step: every value on the chain is a vector (a tensor with at
//! most one dimension above 1), so shape operators are no-ops and the chain
//! becomes a [`Layer`](crate::network::Layer) list. Constants (initializers, `Constant` nodes and
//! arithmetic on them, such as `std + eps`) are folded first. Nodes that do
//! not lead to the chosen output (a std head, a value head, the GRU's
//! `h_out`) are ignored. Conversions, and where they are not bit-exact:
//!
//! | ONNX | becomes |
//! |---|---|
//! | `Gemm` (any `alpha`, `beta`, `transB`; `transA = 0`), `MatMul` + `Add` | `dense` (`alpha ≠ 1` scales the weights in f32) |
//! | `Sub`/`Add`/`Mul`/`Div` by a constant, `(x − mean)/(std + eps)` | `normalize` (division becomes a multiply by the f32 reciprocal: ≤ 1 ulp) |
//! | `Clip` with `min = −max` after a normalisation | its `clip` |
//! | `Relu`, `LeakyRelu`, `Tanh`, `Sigmoid`, `Elu`, `Sigmoid` + `Mul` (SiLU) | the activation |
//! | `GRU` (`linear_before_reset = 1`, forward, default activations) | `gru` (gates reordered z r h → r z n) |
//! | trailing `ArgMax` / `Clip` / `Max`+`Min` | the `categorical_argmax` / `gaussian_mean` head |
//! | `Identity`, `Flatten`, `Reshape`, `Squeeze`, `Unsqueeze`, `Transpose`, `Dropout` | nothing |
//!
//! `Softplus` is accepted only off the action path (it feeds a std head).

use std::collections::HashSet;
use std::path::Path;

use super::convert::Walk;
use super::fold::fold_constants;
use super::graph::{broadcast, node_label, vector_width, Ctx};
use super::proto::ModelProto;
use super::{meta, read_proto, ImportError, ImportReport};
use crate::model::{ActionHead, Model, Provenance};

/// The action head to put on an imported network (ONNX does not carry one).
#[derive(Debug, Clone, PartialEq)]
pub enum HeadChoice {
    /// gpo's own metadata if the file has it, else a trailing `ArgMax` or
    /// clamp, else [`ActionHead::Identity`].
    Auto,
    /// `low + (high − low)·(tanh(y) + 1)/2`.
    Tanh {
        /// Lower limits, one per output or one for all.
        low: Vec<f32>,
        /// Upper limits.
        high: Vec<f32>,
    },
    /// `y` clipped to `[low, high]`.
    Clip {
        /// Lower limits, one per output or one for all.
        low: Vec<f32>,
        /// Upper limits.
        high: Vec<f32>,
    },
    /// Index of the largest output.
    Argmax,
    /// The output as it is.
    Identity,
}

/// What to import.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    /// The head.
    pub head: HeadChoice,
    /// Observation input; default: the first graph input that is neither a
    /// constant nor a GRU's initial state.
    pub input: Option<String>,
    /// Action output; default: gpo's head input if the file is ours, else the
    /// first graph output.
    pub output: Option<String>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            head: HeadChoice::Auto,
            input: None,
            output: None,
        }
    }
}

/// Reads `path` and imports it.
pub fn import_file(
    path: &Path,
    opts: &ImportOptions,
) -> Result<(Model, ImportReport), ImportError> {
    let proto = read_proto(path)?;
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let sha = crate::document::sha256_hex(&bytes);
    import(&proto, path, &sha, opts)
}

/// Imports a decoded model; `path` and `sha256` are the file's, for messages and provenance.
pub fn import(
    proto: &ModelProto,
    path: &Path,
    sha256: &str,
    opts: &ImportOptions,
) -> Result<(Model, ImportReport), ImportError> {
    let ctx = Ctx { path };
    let g = proto
        .graph
        .as_ref()
        .ok_or_else(|| ctx.err("model", "has no graph"))?;
    if let Some(o) = proto
        .opset_import
        .iter()
        .find(|o| o.domain.is_empty() || o.domain == "ai.onnx")
    {
        if o.version < 7 {
            return Err(ctx.err(
                "opset_import",
                format!(
                    "opset {} is older than 7, which this importer reads",
                    o.version
                ),
            ));
        }
    }
    let meta_of = |k: &str| {
        proto
            .metadata_props
            .iter()
            .find(|p| p.key == k)
            .map(|p| p.value.clone())
    };
    let consts = fold_constants(&ctx, g)?;
    let is_const = |s: &str| consts.contains_key(s);

    // GRU initial states are graph inputs too; they are state, not observations.
    let state_names: HashSet<String> = g
        .node
        .iter()
        .filter(|n| n.op_type == "GRU")
        .filter_map(|n| n.input.get(5).cloned())
        .filter(|s| !s.is_empty())
        .collect();
    let input = match &opts.input {
        Some(name) => g.input.iter().find(|v| &v.name == name).ok_or_else(|| {
            ctx.err(
                format!("--input {name:?}"),
                format!(
                    "is not a graph input (inputs: {})",
                    g.input
                        .iter()
                        .map(|v| v.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
        })?,
        None => g
            .input
            .iter()
            .find(|v| !is_const(&v.name) && !state_names.contains(&v.name))
            .ok_or_else(|| ctx.err("graph", "has no input that is not a constant"))?,
    };
    let obs_dim = vector_width(input).ok_or_else(|| {
        ctx.err(
            format!("graph input {:?}", input.name),
            "needs a fixed float shape [n], [1, n] or [batch, n]",
        )
    })?;
    let head_meta = meta_of(meta::HEAD);
    let output = match &opts.output {
        Some(name) => name.clone(),
        None => match (&head_meta, meta_of(meta::HEAD_INPUT)) {
            (Some(_), Some(h)) if matches!(opts.head, HeadChoice::Auto) => h,
            _ => g
                .output
                .first()
                .map(|v| v.name.clone())
                .ok_or_else(|| ctx.err("graph", "has no outputs"))?,
        },
    };

    let mut walk = Walk::new(
        Ctx { path },
        g,
        &consts,
        &input.name,
        output.clone(),
        obs_dim,
    )?;
    walk.report.ignored = g
        .node
        .iter()
        .enumerate()
        .filter(|(i, n)| {
            !walk.on_path_nodes.contains(i)
                && n.op_type != "Constant"
                && !n.output.iter().all(|o| is_const(o))
        })
        .map(|(i, n)| node_label(i, n))
        .collect();
    walk.run(input.name.clone())?;
    let Walk {
        chain,
        report,
        head_from_graph,
        ..
    } = walk;
    let width = chain.width;
    let limits = |low: &[f32], high: &[f32]| -> Result<(Vec<f32>, Vec<f32>), ImportError> {
        let l = broadcast(low, width);
        let h = broadcast(high, width);
        match (l, h) {
            (Some(l), Some(h)) => Ok((l, h)),
            _ => Err(ctx.err(
                "--low/--high",
                format!("give 1 or {width} values each (the network has {width} outputs); got {} and {}", low.len(), high.len()),
            )),
        }
    };
    let head = match &opts.head {
        HeadChoice::Tanh { low, high } => {
            let (low, high) = limits(low, high)?;
            ActionHead::TanhGaussianMean { low, high }
        }
        HeadChoice::Clip { low, high } => {
            let (low, high) = limits(low, high)?;
            ActionHead::GaussianMean { low, high }
        }
        HeadChoice::Argmax => ActionHead::CategoricalArgmax { actions: width },
        HeadChoice::Identity => ActionHead::Identity { outputs: width },
        HeadChoice::Auto => match (&head_meta, &head_from_graph) {
            (_, Some(h)) => h.clone(),
            (Some(json), None) => serde_json::from_str(json)
                .map_err(|e| ctx.err(format!("metadata {:?}", meta::HEAD), e.to_string()))?,
            (None, None) => ActionHead::Identity { outputs: width },
        },
    };
    if head_from_graph.is_some() && !matches!(opts.head, HeadChoice::Auto) {
        return Err(ctx.err(
            format!("output {output:?}"),
            "the graph ends in its own head (ArgMax or a clamp); drop --head, or pick the output before it with --output",
        ));
    }
    let provenance = match meta_of(meta::PROVENANCE) {
        Some(json) => serde_json::from_str(&json)
            .map_err(|e| ctx.err(format!("metadata {:?}", meta::PROVENANCE), e.to_string()))?,
        None => Provenance {
            checkpoint_sha256: sha256.into(),
            task: "imported".into(),
            algo: match (
                proto.producer_name.as_str(),
                proto.producer_version.as_str(),
            ) {
                ("", _) => "onnx".into(),
                (name, "") => format!("onnx ({name})"),
                (name, version) => format!("onnx ({name} {version})"),
            },
            seed: 0,
            env_steps: 0,
        },
    };
    let names = |key: &str| -> Result<Vec<String>, ImportError> {
        meta_of(key).map_or(Ok(Vec::new()), |json| {
            serde_json::from_str(&json)
                .map_err(|e| ctx.err(format!("metadata {key:?}"), e.to_string()))
        })
    };
    // A gpo history controller: the graph reads the window of `k` observations.
    let history = match meta_of(meta::HISTORY) {
        None => 1,
        Some(text) => match text.parse::<usize>() {
            Ok(k) if k >= 1 && obs_dim % k == 0 => k,
            _ => {
                return Err(ctx.err(
                    format!("metadata {:?}", meta::HISTORY),
                    format!(
                        "{text:?} is not a window length that divides the input width {obs_dim}"
                    ),
                ))
            }
        },
    };
    let model = Model::new(provenance, obs_dim / history, chain.layers, head)
        .with_names(names(meta::OBS_NAMES)?, names(meta::ACTION_NAMES)?)
        .with_history(history);
    model.validate().map_err(|source| ImportError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((model, report))
}
