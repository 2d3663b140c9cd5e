//! ONNX graph → `model.json`: walks the chain from the observation input to the action output.
//!
//! Batch 1, one step: every value on the chain is a vector (a tensor with at
//! most one dimension above 1), so shape operators are no-ops and the chain
//! becomes a [`Layer`] list. Constants (initializers, `Constant` nodes and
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

use std::collections::{HashMap, HashSet};
use std::path::Path;

use sha2::{Digest, Sha256};

use super::proto::{attribute_type, GraphProto, ModelProto, NodeProto, ValueInfoProto};
use super::{decode_tensor, meta, read_proto, Const, ImportError, Values, SUPPORTED_OPS};
use crate::model::{ActionHead, Model, Provenance};
use crate::network::Layer;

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

/// What the import found besides the model.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    /// The observation input's name.
    pub input: String,
    /// The output the chain ends at.
    pub output: String,
    /// GRU initial-state inputs, in layer order (the model keeps them as state).
    pub state_inputs: Vec<String>,
    /// Nodes converted, `op_type` each, in order.
    pub converted: Vec<String>,
    /// Nodes off the action path, ignored (`name (op)`).
    pub ignored: Vec<String>,
    /// Conversions that are not bit-exact, one sentence each.
    pub notes: Vec<String>,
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
    let sha: String = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    import(&proto, path, &sha, opts)
}

struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, location: impl Into<String>, reason: impl Into<String>) -> ImportError {
        ImportError::Unsupported {
            path: self.path.to_path_buf(),
            location: location.into(),
            reason: reason.into(),
        }
    }
}

fn node_label(i: usize, n: &NodeProto) -> String {
    if n.name.is_empty() {
        format!("node {i} ({})", n.op_type)
    } else {
        format!("node {i} {:?} ({})", n.name, n.op_type)
    }
}

fn attr<'a>(n: &'a NodeProto, name: &str) -> Option<&'a super::proto::AttributeProto> {
    n.attribute.iter().find(|a| a.name == name)
}

fn attr_f(n: &NodeProto, name: &str, default: f32) -> f32 {
    attr(n, name).map_or(default, |a| a.f)
}

fn attr_i(n: &NodeProto, name: &str, default: i64) -> i64 {
    attr(n, name).map_or(default, |a| a.i)
}

fn attr_s(n: &NodeProto, name: &str) -> Option<String> {
    attr(n, name).map(|a| String::from_utf8_lossy(&a.s).into_owned())
}

/// The fixed last dimension of a value, and whether every other one is 1 or symbolic.
fn vector_width(v: &ValueInfoProto) -> Option<usize> {
    let shape = v.r#type.as_ref()?.tensor_type.as_ref()?.shape.as_ref()?;
    let last = shape.dim.last()?;
    let fixed_ok = shape.dim[..shape.dim.len() - 1]
        .iter()
        .all(|d| d.dim_value <= 1 || !d.dim_param.is_empty());
    (last.dim_value > 0 && fixed_ok).then_some(last.dim_value as usize)
}

/// Broadcasts a constant to `n` values (a scalar or `[1]` repeats).
fn broadcast(c: &[f32], n: usize) -> Option<Vec<f32>> {
    match c.len() {
        1 => Some(vec![c[0]; n]),
        m if m == n => Some(c.to_vec()),
        _ => None,
    }
}

/// Folds nodes whose inputs are all constants; returns the constants by name.
fn fold_constants(ctx: &Ctx<'_>, g: &GraphProto) -> Result<HashMap<String, Const>, ImportError> {
    let mut consts = HashMap::new();
    for t in &g.initializer {
        let c = decode_tensor(t).map_err(|r| ctx.err(format!("initializer {:?}", t.name), r))?;
        consts.insert(t.name.clone(), c);
    }
    for (i, n) in g.node.iter().enumerate() {
        let label = || node_label(i, n);
        if n.op_type == "Constant" {
            let c = if let Some(t) = attr(n, "value").and_then(|a| a.t.as_ref()) {
                decode_tensor(t).map_err(|r| ctx.err(label(), r))?
            } else if let Some(a) = attr(n, "value_float") {
                Const::f32(vec![], vec![a.f])
            } else if let Some(a) = attr(n, "value_floats") {
                Const::f32(vec![a.floats.len()], a.floats.clone())
            } else if let Some(a) = attr(n, "value_int") {
                Const {
                    dims: vec![],
                    values: Values::I64(vec![a.i]),
                }
            } else if let Some(a) = attr(n, "value_ints") {
                Const {
                    dims: vec![a.ints.len()],
                    values: Values::I64(a.ints.clone()),
                }
            } else {
                return Err(ctx.err(
                    label(),
                    "a Constant without a value, value_float(s) or value_int(s) attribute",
                ));
            };
            if let Some(o) = n.output.first() {
                consts.insert(o.clone(), c);
            }
            continue;
        }
        let ins: Vec<&str> = n
            .input
            .iter()
            .map(String::as_str)
            .filter(|s| !s.is_empty())
            .collect();
        if ins.is_empty() || !ins.iter().all(|s| consts.contains_key(*s)) {
            continue;
        }
        let a = &consts[ins[0]];
        let folded = match n.op_type.as_str() {
            "Identity" | "Reshape" | "Flatten" | "Squeeze" | "Unsqueeze" | "Cast" => {
                let values = match (&a.values, n.op_type.as_str()) {
                    (Values::I64(v), "Cast") if attr_i(n, "to", 1) == 1 => {
                        Values::F32(v.iter().map(|x| *x as f32).collect())
                    }
                    (v, _) => v.clone(),
                };
                Some(Const {
                    dims: vec![a.len()],
                    values,
                })
            }
            "Neg" | "Sqrt" | "Reciprocal" => a.floats().map(|v| {
                let f = |x: f32| match n.op_type.as_str() {
                    "Neg" => -x,
                    "Sqrt" => x.sqrt(),
                    _ => 1.0 / x,
                };
                Const::f32(a.dims.clone(), v.iter().map(|x| f(*x)).collect())
            }),
            "Transpose" if a.dims.len() == 2 => a.floats().map(|v| {
                let (r, c) = (a.dims[0], a.dims[1]);
                let t = (0..c)
                    .flat_map(|j| (0..r).map(move |i| v[i * c + j]))
                    .collect();
                Const::f32(vec![c, r], t)
            }),
            "Add" | "Sub" | "Mul" | "Div" if ins.len() == 2 => {
                let b = &consts[ins[1]];
                match (a.floats(), b.floats()) {
                    (Some(x), Some(y)) => {
                        let n_out = x.len().max(y.len());
                        match (broadcast(x, n_out), broadcast(y, n_out)) {
                            (Some(x), Some(y)) => {
                                let f = |p: f32, q: f32| match n.op_type.as_str() {
                                    "Add" => p + q,
                                    "Sub" => p - q,
                                    "Mul" => p * q,
                                    _ => p / q,
                                };
                                let dims = if x.len() >= y.len() && a.len() == n_out {
                                    a.dims.clone()
                                } else {
                                    b.dims.clone()
                                };
                                Some(Const::f32(
                                    dims,
                                    x.iter().zip(&y).map(|(p, q)| f(*p, *q)).collect(),
                                ))
                            }
                            _ => None,
                        }
                    }
                    _ => None,
                }
            }
            _ => None,
        };
        match folded {
            Some(c) => {
                if let Some(o) = n.output.first() {
                    consts.insert(o.clone(), c);
                }
            }
            None => {
                return Err(ctx.err(
                    label(),
                    "an operation on constants that cannot be folded (supported: Identity, Reshape, Flatten, Squeeze, Unsqueeze, Cast, Neg, Sqrt, Reciprocal, 2-D Transpose, and Add/Sub/Mul/Div of equal or scalar shapes)",
                ))
            }
        }
    }
    Ok(consts)
}

/// Layers built so far, with what the next node may merge into.
struct Chain {
    layers: Vec<Layer>,
    width: usize,
    /// The last layer is a `MatMul` dense with no bias yet.
    open_matmul: bool,
}

impl Chain {
    /// The last layer if it is a normalisation that a following `Mul`/`Div`
    /// (unit scale, no clip) or `Clip` (no clip yet) can still merge into.
    fn last_normalize(&mut self) -> Option<(&mut Vec<f32>, &mut Option<f32>)> {
        match self.layers.last_mut() {
            Some(Layer::Normalize { inv_std, clip, .. }) => Some((inv_std, clip)),
            _ => None,
        }
    }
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

    // Which values lead to the output.
    let producer: HashMap<&str, usize> = g
        .node
        .iter()
        .enumerate()
        .flat_map(|(i, n)| n.output.iter().map(move |o| (o.as_str(), i)))
        .collect();
    if !producer.contains_key(output.as_str()) && output != input.name {
        return Err(ctx.err(
            format!("output {output:?}"),
            format!(
                "is produced by no node (outputs: {})",
                g.output
                    .iter()
                    .map(|v| v.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let mut on_path_nodes = HashSet::new();
    let mut on_path_values: HashSet<String> = HashSet::new();
    let mut stack = vec![output.clone()];
    while let Some(v) = stack.pop() {
        if !on_path_values.insert(v.clone()) {
            continue;
        }
        if let Some(&i) = producer.get(v.as_str()) {
            if on_path_nodes.insert(i) {
                stack.extend(g.node[i].input.iter().filter(|s| !s.is_empty()).cloned());
            }
        }
    }
    if !on_path_values.contains(&input.name) {
        return Err(ctx.err(
            format!("output {output:?}"),
            format!("does not depend on the input {:?}", input.name),
        ));
    }

    let mut chain = Chain {
        layers: Vec::new(),
        width: obs_dim,
        open_matmul: false,
    };
    let mut report = ImportReport {
        input: input.name.clone(),
        output: output.clone(),
        state_inputs: Vec::new(),
        converted: Vec::new(),
        ignored: g
            .node
            .iter()
            .enumerate()
            .filter(|(i, n)| {
                !on_path_nodes.contains(i)
                    && n.op_type != "Constant"
                    && !n.output.iter().all(|o| is_const(o))
            })
            .map(|(i, n)| node_label(i, n))
            .collect(),
        notes: Vec::new(),
    };
    let mut head_from_graph: Option<ActionHead> = None;
    let mut data = input.name.clone();
    let mut done = HashSet::new();
    while data != output {
        let consumers: Vec<usize> = g
            .node
            .iter()
            .enumerate()
            .filter(|(i, n)| {
                on_path_nodes.contains(i) && !done.contains(i) && n.input.iter().any(|s| *s == data)
            })
            .map(|(i, _)| i)
            .collect();
        let (i, n) = match consumers.as_slice() {
            [] => {
                return Err(ctx.err(
                    format!("value {data:?}"),
                    format!("is not consumed on the way to output {output:?}"),
                ))
            }
            [i] => (*i, &g.node[*i]),
            [a, b] => {
                // SiLU as PyTorch writes it: Mul(x, Sigmoid(x)).
                let (s, m) = if g.node[*a].op_type == "Sigmoid" {
                    (*a, *b)
                } else {
                    (*b, *a)
                };
                let (sn, mn) = (&g.node[s], &g.node[m]);
                let sig_out = sn.output.first().cloned().unwrap_or_default();
                if sn.op_type == "Sigmoid" && mn.op_type == "Mul" && mn.input.contains(&sig_out) {
                    chain.layers.push(Layer::Silu);
                    chain.open_matmul = false;
                    report.converted.push("Sigmoid+Mul".into());
                    done.insert(s);
                    done.insert(m);
                    data = mn.output.first().cloned().unwrap_or_default();
                    continue;
                }
                return Err(ctx.err(
                    format!("value {data:?}"),
                    format!(
                        "feeds two nodes ({} and {}): only chains (and SiLU's Sigmoid+Mul) are supported",
                        node_label(*a, &g.node[*a]),
                        node_label(*b, &g.node[*b])
                    ),
                ));
            }
            more => {
                return Err(ctx.err(
                    format!("value {data:?}"),
                    format!(
                        "feeds {} nodes ({}): only chains are supported",
                        more.len(),
                        more.iter()
                            .map(|i| node_label(*i, &g.node[*i]))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ))
            }
        };
        done.insert(i);
        let label = node_label(i, n);
        let out = n
            .output
            .first()
            .cloned()
            .ok_or_else(|| ctx.err(&label, "has no output"))?;
        if !n.domain.is_empty() && n.domain != "ai.onnx" {
            return Err(ctx.err(
                &label,
                format!(
                    "is in domain {:?}; only standard ONNX operators are supported",
                    n.domain
                ),
            ));
        }
        // The constant operand of a binary node, and whether data is the first operand.
        let other = |data: &str| -> Result<(Const, bool), ImportError> {
            let ins: Vec<&String> = n.input.iter().filter(|s| !s.is_empty()).collect();
            if ins.len() != 2 {
                return Err(ctx.err(&label, format!("has {} inputs, expected 2", ins.len())));
            }
            let (c, first) = if ins[0] == data {
                (ins[1], true)
            } else {
                (ins[0], false)
            };
            let k = consts.get(c.as_str()).ok_or_else(|| {
                ctx.err(&label, format!("operand {c:?} is not a constant: only operations with constants are supported on the action path"))
            })?;
            Ok((k.clone(), first))
        };
        let width = chain.width;
        let vector = |c: &Const, what: &str| -> Result<Vec<f32>, ImportError> {
            let v = c
                .floats()
                .ok_or_else(|| ctx.err(&label, format!("{what} is an integer tensor")))?;
            broadcast(v, width).ok_or_else(|| {
                ctx.err(
                    &label,
                    format!(
                        "{what} has {} values, expected 1 or {width} (the width here)",
                        v.len()
                    ),
                )
            })
        };
        let mut open_matmul = false;
        let mut next_data = out.clone();
        match n.op_type.as_str() {
            "Gemm" => {
                if n.input.first() != Some(&data) || attr_i(n, "transA", 0) != 0 {
                    return Err(ctx.err(&label, "the observation path must be input A with transA = 0"));
                }
                let b = n.input.get(1).and_then(|s| consts.get(s)).ok_or_else(|| ctx.err(&label, "input B is not a constant"))?;
                let w = b.floats().ok_or_else(|| ctx.err(&label, "input B is an integer tensor"))?;
                if b.dims.len() != 2 {
                    return Err(ctx.err(&label, format!("input B has shape {:?}, expected 2-D", b.dims)));
                }
                let trans_b = attr_i(n, "transB", 0) != 0;
                let (rows, cols) = if trans_b { (b.dims[0], b.dims[1]) } else { (b.dims[1], b.dims[0]) };
                if cols != width {
                    return Err(ctx.err(&label, format!("input B takes {cols} inputs, but the value here has {width}")));
                }
                let alpha = attr_f(n, "alpha", 1.0);
                let beta = attr_f(n, "beta", 1.0);
                let weight: Vec<Vec<f32>> = (0..rows)
                    .map(|r| {
                        (0..cols)
                            .map(|c| {
                                let v = if trans_b { w[r * cols + c] } else { w[c * rows + r] };
                                if alpha == 1.0 { v } else { alpha * v }
                            })
                            .collect()
                    })
                    .collect();
                let bias = match n.input.get(2).filter(|s| !s.is_empty()) {
                    None => vec![0.0; rows],
                    Some(c) => {
                        let k = consts.get(c).ok_or_else(|| ctx.err(&label, "input C is not a constant"))?;
                        let v = k.floats().ok_or_else(|| ctx.err(&label, "input C is an integer tensor"))?;
                        broadcast(v, rows)
                            .ok_or_else(|| ctx.err(&label, format!("input C has {} values, expected 1 or {rows}", v.len())))?
                            .into_iter()
                            .map(|x| if beta == 1.0 { x } else { beta * x })
                            .collect()
                    }
                };
                if alpha != 1.0 || beta != 1.0 {
                    report.notes.push(format!("{label}: alpha/beta folded into the weights in f32"));
                }
                chain.layers.push(Layer::Dense { weight, bias });
                chain.width = rows;
            }
            "MatMul" => {
                let (k, first) = other(&data)?;
                let w = k.floats().ok_or_else(|| ctx.err(&label, "the weight is an integer tensor"))?;
                if !first || k.dims.len() != 2 || k.dims[0] != width {
                    return Err(ctx.err(&label, format!("expected x·W with W of shape [{width}, out], got W {}of shape {:?}", if first { "" } else { "first, " }, k.dims)));
                }
                let rows = k.dims[1];
                let weight = (0..rows).map(|r| (0..width).map(|c| w[c * rows + r]).collect()).collect();
                chain.layers.push(Layer::Dense { weight, bias: vec![0.0; rows] });
                chain.width = rows;
                open_matmul = true;
            }
            "Add" | "Sub" | "Mul" | "Div" => {
                let (k, first) = other(&data)?;
                let v = vector(&k, "the constant")?;
                let op = n.op_type.as_str();
                if op == "Add" && chain.open_matmul {
                    if let Some(Layer::Dense { bias, .. }) = chain.layers.last_mut() {
                        *bias = v;
                    }
                } else if (op == "Mul" || op == "Div") && !first && op == "Div" {
                    return Err(ctx.err(&label, "c / x is not supported (only x / c)"));
                } else {
                    let scale: Option<Vec<f32>> = match op {
                        "Mul" => Some(v.clone()),
                        "Div" => {
                            report.notes.push(format!("{label}: division by a constant becomes a multiply by its f32 reciprocal (≤ 1 ulp)"));
                            Some(v.iter().map(|x| 1.0 / x).collect())
                        }
                        _ => None,
                    };
                    let merged = match (&scale, chain.last_normalize()) {
                        (Some(s), Some((inv, clip))) if clip.is_none() && inv.iter().all(|x| *x == 1.0) => {
                            *inv = s.clone();
                            true
                        }
                        _ => false,
                    };
                    if !merged {
                        chain.layers.push(match (op, first) {
                            ("Sub", true) => Layer::Normalize { mean: v, inv_std: vec![1.0; width], clip: None },
                            // c − x = (x − c)·(−1), exactly.
                            ("Sub", false) => Layer::Normalize { mean: v, inv_std: vec![-1.0; width], clip: None },
                            // x + c = x − (−c), exactly.
                            ("Add", _) => Layer::Normalize { mean: v.iter().map(|x| -x).collect(), inv_std: vec![1.0; width], clip: None },
                            _ => Layer::Normalize { mean: vec![0.0; width], inv_std: scale.unwrap_or_default(), clip: None },
                        });
                    }
                }
            }
            "Clip" | "Max" | "Min" => {
                let (lo, hi) = clip_bounds(&ctx, &label, n, &data, &consts, width)?;
                let symmetric = match (&lo, &hi) {
                    (Some(l), Some(h)) => {
                        let c = h[0];
                        (c > 0.0 && h.iter().all(|x| *x == c) && l.iter().all(|x| *x == -c)).then_some(c)
                    }
                    _ => None,
                };
                let merged = match (symmetric, chain.last_normalize()) {
                    (Some(c), Some((_, clip))) if clip.is_none() => {
                        *clip = Some(c);
                        true
                    }
                    _ => false,
                };
                if !merged {
                    // A clamp between the two limits, on the last node: the clip head.
                    let tail = out == output;
                    let max_then_min = n.op_type == "Max" && {
                        let next = g.node.iter().enumerate().find(|(j, m)| on_path_nodes.contains(j) && m.op_type == "Min" && m.input.contains(&out));
                        next.and_then(|(j, m)| {
                            let (_, h) = clip_bounds(&ctx, &label, m, &out, &consts, width).ok()?;
                            (m.output.first() == Some(&output)).then_some((j, h?))
                        })
                        .map(|(j, h)| {
                            done.insert(j);
                            head_from_graph = lo.clone().map(|low| ActionHead::GaussianMean { low, high: h });
                            next_data = output.clone();
                        })
                        .is_some()
                    };
                    if max_then_min {
                    } else if tail && n.op_type == "Clip" && lo.is_some() && hi.is_some() {
                        head_from_graph = Some(ActionHead::GaussianMean {
                            low: lo.unwrap_or_default(),
                            high: hi.unwrap_or_default(),
                        });
                    } else {
                        return Err(ctx.err(&label, "a clamp is supported as a normalisation's symmetric clip (min = −max) or as the last node before the output (it becomes the clip head)"));
                    }
                }
            }
            "Relu" => chain.layers.push(Layer::Relu),
            "LeakyRelu" => chain.layers.push(Layer::LeakyRelu { alpha: attr_f(n, "alpha", 0.01) }),
            "Tanh" => chain.layers.push(Layer::Tanh),
            "Sigmoid" => chain.layers.push(Layer::Sigmoid),
            "Elu" => chain.layers.push(Layer::Elu { alpha: attr_f(n, "alpha", 1.0) }),
            "Identity" => chain.layers.push(Layer::Identity),
            "Softplus" => {
                return Err(ctx.err(&label, format!("Softplus is on the path to the action output {output:?}; it is supported only where it feeds a std head (choose the mean's output with --output)")))
            }
            "Flatten" | "Reshape" | "Squeeze" | "Unsqueeze" | "Transpose" | "Dropout" => {
                if n.op_type == "Reshape" {
                    if let Some(shape) = n.input.get(1).and_then(|s| consts.get(s)).and_then(Const::ints) {
                        let fixed: i64 = shape.iter().filter(|d| **d > 0).product();
                        if !shape.contains(&-1) && !shape.contains(&0) && fixed != width as i64 {
                            return Err(ctx.err(&label, format!("reshapes a vector of {width} to {shape:?}")));
                        }
                    }
                }
                if n.op_type == "Dropout" && n.input.get(2).is_some_and(|s| !s.is_empty()) {
                    return Err(ctx.err(&label, "Dropout with a training_mode input is not supported"));
                }
            }
            "GRU" => {
                let gru = gru_layer(&ctx, &label, n, &data, &consts, width)?;
                let hidden = gru.gru_hidden().unwrap_or(0);
                match n.input.get(5).filter(|s| !s.is_empty()) {
                    Some(h) if g.input.iter().any(|v| &v.name == h) => report.state_inputs.push(h.clone()),
                    Some(h) => return Err(ctx.err(&label, format!("initial_h {h:?} is not a graph input: the model's state must come in as an input (h_in) and go out as an output (h_out)"))),
                    None => return Err(ctx.err(&label, "has no initial_h input, so the ONNX model carries no state from one call to the next; export it with the hidden state as an input and Y_h as an output")),
                }
                chain.layers.push(gru);
                chain.width = hidden;
                // Y or Y_h, whichever leads to the output (equal for one step).
                next_data = n
                    .output
                    .iter()
                    .find(|o| !o.is_empty() && on_path_values.contains(*o))
                    .cloned()
                    .unwrap_or(out.clone());
            }
            "ArgMax" => {
                if out != output {
                    return Err(ctx.err(&label, "ArgMax is supported only as the last node (it becomes the argmax head)"));
                }
                if attr_i(n, "select_last_index", 0) != 0 {
                    return Err(ctx.err(&label, "select_last_index = 1 picks the last of equal logits; gpo's argmax picks the first"));
                }
                head_from_graph = Some(ActionHead::CategoricalArgmax { actions: width });
            }
            other => {
                return Err(ctx.err(
                    &label,
                    format!("operator {other} is not supported (supported: {})", SUPPORTED_OPS.join(", ")),
                ))
            }
        }
        report.converted.push(n.op_type.clone());
        chain.open_matmul = open_matmul;
        data = next_data;
    }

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
            algo: if proto.producer_name.is_empty() {
                "onnx".into()
            } else {
                format!("onnx ({} {})", proto.producer_name, proto.producer_version)
                    .trim_end()
                    .to_owned()
                    .replace(" )", ")")
            },
            seed: 0,
            env_steps: 0,
        },
    };
    let model = Model::new(provenance, obs_dim, chain.layers, head);
    model.validate().map_err(|source| ImportError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((model, report))
}

/// The lower and upper bounds of `Clip` (inputs or, before opset 11,
/// attributes), `Max` (lower) or `Min` (upper), broadcast to `width`.
fn clip_bounds(
    ctx: &Ctx<'_>,
    label: &str,
    n: &NodeProto,
    data: &str,
    consts: &HashMap<String, Const>,
    width: usize,
) -> Result<(Option<Vec<f32>>, Option<Vec<f32>>), ImportError> {
    let get = |s: Option<&String>| -> Result<Option<Vec<f32>>, ImportError> {
        match s.filter(|s| !s.is_empty() && s.as_str() != data) {
            None => Ok(None),
            Some(s) => {
                let c = consts
                    .get(s)
                    .ok_or_else(|| ctx.err(label, format!("bound {s:?} is not a constant")))?;
                let v = c
                    .floats()
                    .ok_or_else(|| ctx.err(label, "a bound is an integer tensor"))?;
                broadcast(v, width).map(Some).ok_or_else(|| {
                    ctx.err(
                        label,
                        format!("a bound has {} values, expected 1 or {width}", v.len()),
                    )
                })
            }
        }
    };
    let other = n.input.iter().find(|s| s.as_str() != data);
    Ok(match n.op_type.as_str() {
        "Max" => (get(other)?, None),
        "Min" => (None, get(other)?),
        _ => {
            let (mut lo, mut hi) = (get(n.input.get(1))?, get(n.input.get(2))?);
            if let Some(a) = attr(n, "min") {
                lo = Some(vec![a.f; width]);
            }
            if let Some(a) = attr(n, "max") {
                hi = Some(vec![a.f; width]);
            }
            (lo, hi)
        }
    })
}

/// A `GRU` node → [`Layer::Gru`]: checks the attributes, reorders gates z r h → r z n.
fn gru_layer(
    ctx: &Ctx<'_>,
    label: &str,
    n: &NodeProto,
    data: &str,
    consts: &HashMap<String, Const>,
    width: usize,
) -> Result<Layer, ImportError> {
    if n.input.first().map(String::as_str) != Some(data) {
        return Err(ctx.err(label, "the observation path must be input X"));
    }
    if attr_i(n, "linear_before_reset", 0) != 1 {
        return Err(ctx.err(
            format!("{label}, attribute linear_before_reset"),
            "is 0: the reset gate is applied before the hidden-state product, which PyTorch's GRU (and gpo's) does not do; only linear_before_reset = 1 is supported",
        ));
    }
    if let Some(d) = attr_s(n, "direction").filter(|d| d != "forward") {
        return Err(ctx.err(
            format!("{label}, attribute direction"),
            format!("is {d:?}; only \"forward\" is supported"),
        ));
    }
    if let Some(a) = attr(n, "activations") {
        let names: Vec<String> = a
            .strings
            .iter()
            .map(|s| String::from_utf8_lossy(s).to_lowercase())
            .collect();
        if names != ["sigmoid", "tanh"] {
            return Err(ctx.err(
                format!("{label}, attribute activations"),
                format!("is {names:?}; only the default [Sigmoid, Tanh] is supported"),
            ));
        }
    }
    if attr(n, "clip").is_some() {
        return Err(ctx.err(
            format!("{label}, attribute clip"),
            "cell clipping is not supported",
        ));
    }
    if attr_i(n, "layout", 0) != 0 {
        return Err(ctx.err(
            format!("{label}, attribute layout"),
            "only layout 0 is supported",
        ));
    }
    if n.input.get(4).is_some_and(|s| !s.is_empty()) {
        if let Some(lens) = n
            .input
            .get(4)
            .and_then(|s| consts.get(s))
            .and_then(Const::ints)
        {
            if lens.iter().any(|l| *l != 1) {
                return Err(ctx.err(
                    label,
                    format!("sequence_lens is {lens:?}; one step per call is supported"),
                ));
            }
        }
    }
    let get = |k: usize, what: &str| -> Result<&Const, ImportError> {
        n.input
            .get(k)
            .filter(|s| !s.is_empty())
            .and_then(|s| consts.get(s))
            .ok_or_else(|| ctx.err(label, format!("input {what} is missing or not a constant")))
    };
    let w = get(1, "W")?;
    let r = get(2, "R")?;
    let hidden = r.dims.last().copied().unwrap_or(0);
    if hidden == 0 || w.dims != [1, 3 * hidden, width] || r.dims != [1, 3 * hidden, hidden] {
        return Err(ctx.err(
            label,
            format!(
                "W has shape {:?} and R {:?}; expected [1, {}, {width}] and [1, {}, {hidden}]",
                w.dims,
                r.dims,
                3 * hidden,
                3 * hidden
            ),
        ));
    }
    if let Some(hs) = attr(n, "hidden_size").filter(|a| a.r#type == attribute_type::INT) {
        if hs.i as usize != hidden {
            return Err(ctx.err(
                format!("{label}, attribute hidden_size"),
                format!("is {}, but R has {hidden} columns", hs.i),
            ));
        }
    }
    let bias = match n.input.get(3).filter(|s| !s.is_empty()) {
        Some(_) => {
            let b = get(3, "B")?;
            let v = b
                .floats()
                .ok_or_else(|| ctx.err(label, "B is an integer tensor"))?
                .to_vec();
            if v.len() != 6 * hidden {
                return Err(ctx.err(
                    label,
                    format!("B has {} values, expected {}", v.len(), 6 * hidden),
                ));
            }
            v
        }
        None => vec![0.0; 6 * hidden],
    };
    let (wv, rv) = match (w.floats(), r.floats()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err(ctx.err(label, "W or R is an integer tensor")),
    };
    // ONNX blocks z, r, h; PyTorch's (and gpo's) r, z, n.
    let order = [1usize, 0, 2];
    let rows = |m: &[f32], cols: usize| -> Vec<Vec<f32>> {
        order
            .iter()
            .flat_map(|g| (0..hidden).map(move |j| (g * hidden + j) * cols))
            .map(|start| m[start..start + cols].to_vec())
            .collect()
    };
    let reorder = |b: &[f32]| -> Vec<f32> {
        order
            .iter()
            .flat_map(|g| b[g * hidden..(g + 1) * hidden].to_vec())
            .collect()
    };
    Ok(Layer::Gru {
        weight_ih: rows(wv, width),
        weight_hh: rows(rv, hidden),
        bias_ih: reorder(&bias[..3 * hidden]),
        bias_hh: reorder(&bias[3 * hidden..]),
    })
}
