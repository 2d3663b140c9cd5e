//! ONNX in and out, cross-checked: PyTorch's exports import, our exports run in tract and onnxruntime, and model.json → ONNX → model.json is bit-exact.
//!
//! Agreement is measured as the largest `|Δ|` and the largest distance in
//! ULPs (`|Δ| / ulp(max(|a|, |b|, 1))`, so values below 1 are measured at
//! the scale of 1 (the scale of the summands) instead of their own, where summation order alone can
//! move every bit). Tolerances are stated per activation in [`tolerance`];
//! the figures are printed and written to `target/onnx-agreement.txt`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gpo_export::interp::Interpreter;
use gpo_export::model::{ActionHead, Model, Provenance};
use gpo_export::network::Layer;
use gpo_export::onnx::import::{import_file, HeadChoice, ImportOptions};
use gpo_export::onnx::{proto, write};
use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tract_onnx::prelude::*;

/// Tolerance in ULPs at output scale, per activation family: twice the
/// largest difference measured here (tract 0.21, onnxruntime 1.2x, torch 2.5),
/// so that a runtime upgrade does not fail CI but a wrong operator does (a
/// wrong gate order or missed normalisation is off by ≫ 10⁴ ULPs). Sources of
/// difference: summation order (every family), the runtime's `tanh`/`exp`
/// against tract's and onnxruntime's own, and the ÷ → × reciprocal of imported
/// normalisations, amplified by the layers after them.
fn tolerance(family: &str) -> f64 {
    match family {
        "relu" | "leaky_relu" | "tanh" | "sigmoid" | "silu" | "gru" => 8.0,
        "elu" => 12.0,
        other => panic!("no tolerance stated for {other}"),
    }
}

#[derive(Debug, Default, Clone, Copy)]
struct Agreement {
    max_abs: f64,
    max_ulps: f64,
    values: usize,
}

impl Agreement {
    fn add(&mut self, ours: &[f32], theirs: &[f32]) {
        assert_eq!(ours.len(), theirs.len());
        for (a, b) in ours.iter().zip(theirs) {
            let d = (f64::from(*a) - f64::from(*b)).abs();
            let scale = a.abs().max(b.abs()).max(1.0);
            let ulp = f64::from(f32::from_bits(scale.to_bits() + 1) - scale);
            self.max_abs = self.max_abs.max(d);
            self.max_ulps = self.max_ulps.max(d / ulp);
            self.values += 1;
        }
    }
}

struct Steps {
    reset: Vec<bool>,
    obs: Vec<Vec<f32>>,
}

fn random_steps(obs_dim: usize, n: usize, seed: u64) -> Steps {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Steps {
        reset: (0..n).map(|t| t % 16 == 0).collect(),
        obs: (0..n)
            .map(|_| (0..obs_dim).map(|_| rng.gen_range(-3.0f32..3.0)).collect())
            .collect(),
    }
}

/// Our interpreter's head input and action per step.
fn ours(model: &Model, steps: &Steps) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let mut it = Interpreter::new(model).unwrap();
    let mut heads = Vec::new();
    let mut actions = Vec::new();
    for (r, o) in steps.reset.iter().zip(&steps.obs) {
        if *r {
            it.reset();
        }
        let state: Vec<Vec<f32>> = it.state().to_vec();
        heads.push(it.head_input(o).unwrap().to_vec());
        // The same step again from the same state, for the action.
        it.state_mut()
            .iter_mut()
            .zip(&state)
            .for_each(|(s, v)| s.copy_from_slice(v));
        actions.push(it.act(o).unwrap().to_vec());
    }
    (heads, actions)
}

/// tract on an ONNX file: the named output per step, recurrent state carried
/// from `state_out[k]` to `state_in[k]`.
fn tract(
    path: &Path,
    output: &str,
    state_in: &[&str],
    state_out: &[&str],
    steps: &Steps,
) -> Vec<Vec<f32>> {
    let mut outputs = vec![output.to_string()];
    outputs.extend(state_out.iter().map(|s| s.to_string()));
    let model = tract_onnx::onnx()
        .model_for_path(path)
        .unwrap()
        .with_output_names(&outputs)
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let hidden: Vec<usize> = (0..state_in.len())
        .map(|k| {
            model
                .model()
                .output_fact(1 + k)
                .unwrap()
                .shape
                .as_concrete()
                .unwrap()[2]
        })
        .collect();
    let mut h: Vec<Vec<f32>> = hidden.iter().map(|n| vec![0.0; *n]).collect();
    let mut out = Vec::new();
    for (r, o) in steps.reset.iter().zip(&steps.obs) {
        if *r {
            h.iter_mut().for_each(|v| v.fill(0.0));
        }
        let mut inputs: TVec<TValue> = tvec!(Tensor::from_shape(&[1, o.len()], o).unwrap().into());
        for v in &h {
            inputs.push(Tensor::from_shape(&[1, 1, v.len()], v).unwrap().into());
        }
        let res = model.run(inputs).unwrap();
        out.push(
            res[0]
                .to_array_view::<f32>()
                .unwrap()
                .iter()
                .copied()
                .collect(),
        );
        for (k, v) in h.iter_mut().enumerate() {
            *v = res[1 + k]
                .to_array_view::<f32>()
                .unwrap()
                .iter()
                .copied()
                .collect();
        }
    }
    out
}

/// onnxruntime (Python) on an ONNX file, `None` if it is not installed (outside CI).
fn onnxruntime(path: &Path, output: &str, steps: &Steps) -> Option<Vec<Vec<f32>>> {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("steps.json");
    let doc: Vec<serde_json::Value> = steps
        .reset
        .iter()
        .zip(&steps.obs)
        .map(|(r, o)| serde_json::json!({"reset": r, "obs": o}))
        .collect();
    std::fs::write(&json, serde_json::to_string(&doc).unwrap()).unwrap();
    let script = support::root().join("tests/support/ort_run.py");
    let out = support::python(
        &script,
        &[path, Path::new(output), &json],
        "onnxruntime numpy",
    )?;
    Some(serde_json::from_slice(&out).unwrap())
}

fn provenance() -> Provenance {
    Provenance {
        checkpoint_sha256: "0".repeat(64),
        task: "synthetic".into(),
        algo: "test".into(),
        seed: 0,
        env_steps: 0,
    }
}

use support::random_dense as dense;

/// A 6-32-32-2 network with `act` after each hidden layer, a clipped
/// normaliser in front, and `head`.
fn synthetic(act: Layer, head: ActionHead, seed: u64) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let norm = Layer::Normalize {
        mean: (0..6).map(|_| rng.gen_range(-0.5..0.5)).collect(),
        inv_std: (0..6).map(|_| rng.gen_range(0.5..2.0)).collect(),
        clip: Some(5.0),
    };
    let layers = vec![
        norm,
        dense(&mut rng, 32, 6),
        act.clone(),
        dense(&mut rng, 32, 32),
        act,
        dense(&mut rng, head.input_dim(), 32),
    ];
    Model::new(provenance(), 6, layers, head)
}

/// A 5 → 16 → GRU 16 → 3 network.
fn synthetic_gru(head: ActionHead, seed: u64) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let h = 16;
    let mut m = |r: usize, c: usize| -> Vec<Vec<f32>> {
        (0..r)
            .map(|_| (0..c).map(|_| rng.gen_range(-0.4..0.4)).collect())
            .collect()
    };
    let (w_ih, w_hh) = (m(3 * h, 16), m(3 * h, h));
    let (b_ih, b_hh) = (m(1, 3 * h).remove(0), m(1, 3 * h).remove(0));
    let enc = dense(&mut rng, 16, 5);
    let out = dense(&mut rng, head.input_dim(), h);
    Model::new(
        provenance(),
        5,
        vec![
            enc,
            Layer::Silu,
            Layer::Gru {
                weight_ih: w_ih,
                weight_hh: w_hh,
                bias_ih: b_ih,
                bias_hh: b_hh,
            },
            out,
        ],
        head,
    )
}

fn limits(n: usize) -> (Vec<f32>, Vec<f32>) {
    (vec![-2.0; n], vec![1.5; n])
}

fn write_onnx(model: &Model, dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(format!("{name}.onnx"));
    write::write_file(model, &p, true).unwrap();
    p
}

#[test]
fn model_json_to_onnx_and_back_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let (lo, hi) = limits(2);
    let mut models = vec![
        (
            "tanh head",
            synthetic(
                Layer::Tanh,
                ActionHead::TanhGaussianMean {
                    low: lo.clone(),
                    high: hi.clone(),
                },
                1,
            ),
        ),
        (
            "clip head",
            synthetic(
                Layer::Elu { alpha: 0.7 },
                ActionHead::GaussianMean { low: lo, high: hi },
                2,
            ),
        ),
        (
            "argmax head",
            synthetic(
                Layer::LeakyRelu { alpha: 0.05 },
                ActionHead::CategoricalArgmax { actions: 4 },
                3,
            ),
        ),
        (
            "identity head",
            synthetic(Layer::Sigmoid, ActionHead::Identity { outputs: 3 }, 4),
        ),
        (
            "silu",
            synthetic(Layer::Silu, ActionHead::Identity { outputs: 2 }, 5),
        ),
        (
            "relu + identity layer",
            synthetic(Layer::Relu, ActionHead::Identity { outputs: 2 }, 6),
        ),
        (
            "gru",
            synthetic_gru(ActionHead::CategoricalArgmax { actions: 3 }, 7),
        ),
    ];
    if let Some((_, m)) = models
        .iter_mut()
        .find(|(n, _)| *n == "relu + identity layer")
    {
        m.layers.insert(3, Layer::Identity);
    }
    // The history golden: its graph reads the window, and metadata brings the window back.
    for name in ["mlp", "gru", "history"] {
        models.push((
            "golden",
            Model::load(&support::golden_dir(name).join("model.json")).unwrap(),
        ));
    }
    for (i, (name, m)) in models.iter().enumerate() {
        let p = write_onnx(m, dir.path(), &format!("m{i}"));
        let (back, _) = import_file(&p, &ImportOptions::default()).unwrap();
        assert_eq!(
            back.to_bytes().unwrap(),
            m.to_bytes().unwrap(),
            "{name}: model.json → ONNX → model.json changed"
        );
        // And the ONNX bytes themselves are reproducible.
        assert_eq!(
            write::to_bytes(&back).unwrap(),
            std::fs::read(&p).unwrap(),
            "{name}"
        );
    }
}

#[test]
fn exported_models_agree_with_tract_and_onnxruntime() {
    let dir = tempfile::tempdir().unwrap();
    let (lo, hi) = limits(2);
    let cases: Vec<(&str, Model)> = vec![
        (
            "relu",
            synthetic(
                Layer::Relu,
                ActionHead::GaussianMean {
                    low: lo.clone(),
                    high: hi.clone(),
                },
                11,
            ),
        ),
        (
            "leaky_relu",
            synthetic(
                Layer::LeakyRelu { alpha: 0.01 },
                ActionHead::CategoricalArgmax { actions: 4 },
                12,
            ),
        ),
        (
            "tanh",
            synthetic(
                Layer::Tanh,
                ActionHead::TanhGaussianMean {
                    low: lo.clone(),
                    high: hi.clone(),
                },
                13,
            ),
        ),
        (
            "sigmoid",
            synthetic(Layer::Sigmoid, ActionHead::Identity { outputs: 2 }, 14),
        ),
        (
            "silu",
            synthetic(Layer::Silu, ActionHead::Identity { outputs: 2 }, 15),
        ),
        (
            "elu",
            synthetic(
                Layer::Elu { alpha: 1.0 },
                ActionHead::Identity { outputs: 2 },
                16,
            ),
        ),
        (
            "gru",
            synthetic_gru(ActionHead::Identity { outputs: 3 }, 17),
        ),
        (
            "golden mlp",
            Model::load(&support::golden_dir("mlp").join("model.json")).unwrap(),
        ),
        (
            "golden gru",
            Model::load(&support::golden_dir("gru").join("model.json")).unwrap(),
        ),
    ];
    let mut table = BTreeMap::new();
    for (name, model) in &cases {
        let path = write_onnx(model, dir.path(), &name.replace(' ', "_"));
        let steps = random_steps(model.obs_dim, 48, 99);
        let (heads, actions) = ours(model, &steps);
        let recurrent = model
            .layers
            .iter()
            .filter(|l| l.gru_hidden().is_some())
            .count();
        let ins: Vec<String> = (0..recurrent).map(|k| format!("h_in_{k}")).collect();
        let outs: Vec<String> = (0..recurrent).map(|k| format!("h_out_{k}")).collect();
        let ins: Vec<&str> = ins.iter().map(String::as_str).collect();
        let outs: Vec<&str> = outs.iter().map(String::as_str).collect();
        let family = match model
            .layers
            .iter()
            .find_map(|l| l.activation().map(|_| l.type_name()))
        {
            _ if name.contains("gru") => "gru",
            Some(f) => f,
            None => "relu",
        };
        let mut agree = |runtime: &str, theirs: Vec<Vec<f32>>, ours: &[Vec<f32>]| {
            let mut a = Agreement::default();
            for (x, y) in ours.iter().zip(&theirs) {
                a.add(x, y);
            }
            assert!(
                a.max_ulps <= tolerance(family),
                "{name} vs {runtime}: {a:?} exceeds {} ULPs",
                tolerance(family)
            );
            table.insert((name.to_string(), runtime.to_string()), a);
        };
        agree(
            "tract",
            tract(&path, "head_input", &ins, &outs, &steps),
            &heads,
        );
        if !matches!(model.head, ActionHead::CategoricalArgmax { .. }) {
            agree(
                "tract (action)",
                tract(&path, "action", &ins, &outs, &steps),
                &actions,
            );
        }
        if let Some(o) = onnxruntime(&path, "head_input", &steps) {
            agree("onnxruntime", o, &heads);
        }
    }
    report(
        "exported by gpo (head input; action where continuous)",
        &table,
    );
}

#[test]
fn pytorch_actors_import_and_agree_with_torch_tract_and_onnxruntime() {
    let mut table = BTreeMap::new();
    for (file, outputs, states) in [
        ("mlp_actor", "mean", (vec![], vec![])),
        ("gru_actor", "logits", (vec!["h_in"], vec!["h_out"])),
    ] {
        let path = support::fixture(&format!("onnx/{file}.onnx"));
        let opts = ImportOptions {
            head: HeadChoice::Identity,
            ..Default::default()
        };
        let (model, report) = import_file(&path, &opts).unwrap();
        assert_eq!(report.output, outputs);
        let expected: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(support::fixture(&format!("onnx/{file}.expected.json")))
                .unwrap(),
        )
        .unwrap();
        let json_steps = expected["steps"].as_array().unwrap();
        let f32s = |v: &serde_json::Value| -> Vec<f32> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap() as f32)
                .collect()
        };
        let steps = Steps {
            reset: json_steps
                .iter()
                .map(|s| s["reset"].as_bool().unwrap_or(false))
                .collect(),
            obs: json_steps.iter().map(|s| f32s(&s["obs"])).collect(),
        };
        let torch: Vec<Vec<f32>> = json_steps.iter().map(|s| f32s(&s["output"])).collect();
        let (heads, _) = ours(&model, &steps);
        let family = if file.starts_with("gru") {
            "gru"
        } else {
            "tanh"
        };
        let mut agree = |runtime: &str, theirs: Vec<Vec<f32>>| {
            let mut a = Agreement::default();
            for (x, y) in heads.iter().zip(&theirs) {
                a.add(x, y);
            }
            assert!(
                a.max_ulps <= tolerance(family),
                "{file} vs {runtime}: {a:?}"
            );
            table.insert((file.to_string(), runtime.to_string()), a);
        };
        agree("torch (fixture)", torch);
        agree("tract", tract(&path, outputs, &states.0, &states.1, &steps));
        if let Some(o) = onnxruntime(&path, outputs, &steps) {
            agree("onnxruntime", o);
        }
    }
    report("PyTorch exports imported by gpo", &table);
}

fn report(title: &str, table: &BTreeMap<(String, String), Agreement>) {
    let mut s = format!("{title}\n| model | runtime | values | max abs diff | max ULPs (scale ≥ 1) |\n|---|---|---:|---:|---:|\n");
    for ((m, r), a) in table {
        s += &format!(
            "| {m} | {r} | {} | {:.3e} | {:.1} |\n",
            a.values, a.max_abs, a.max_ulps
        );
    }
    print!("{s}");
    let path = support::root().join("target/onnx-agreement.txt");
    let old = std::fs::read_to_string(&path).unwrap_or_default();
    let kept: String = old
        .split("\n\n")
        .filter(|b| !b.starts_with(title) && !b.trim().is_empty())
        .map(|b| format!("{b}\n\n"))
        .collect();
    std::fs::write(&path, format!("{kept}{s}\n")).unwrap();
}

fn fixture_proto(name: &str) -> proto::ModelProto {
    proto::ModelProto::decode(
        std::fs::read(support::fixture(&format!("onnx/{name}.onnx")))
            .unwrap()
            .as_slice(),
    )
    .unwrap()
}

fn import_err(m: &proto::ModelProto, opts: &ImportOptions) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.onnx");
    std::fs::write(&p, m.encode_to_vec()).unwrap();
    import_file(&p, opts).unwrap_err().to_string()
}

#[test]
fn unsupported_graphs_are_refused_naming_the_node() {
    let d = ImportOptions::default();
    // linear_before_reset = 0.
    let mut m = fixture_proto("gru_actor");
    let g = m.graph.as_mut().unwrap();
    let gru = g.node.iter_mut().find(|n| n.op_type == "GRU").unwrap();
    gru.attribute
        .iter_mut()
        .find(|a| a.name == "linear_before_reset")
        .unwrap()
        .i = 0;
    let e = import_err(&m, &d);
    assert!(
        e.contains("bad.onnx")
            && e.contains("(GRU), attribute linear_before_reset")
            && e.contains("is 0"),
        "{e}"
    );

    // No initial state input.
    let mut m = fixture_proto("gru_actor");
    let gru = m
        .graph
        .as_mut()
        .unwrap()
        .node
        .iter_mut()
        .find(|n| n.op_type == "GRU")
        .unwrap();
    gru.input.truncate(4);
    let e = import_err(&m, &d);
    assert!(e.contains("no initial_h"), "{e}");

    // An operator we do not have.
    let mut m = fixture_proto("mlp_actor");
    m.graph
        .as_mut()
        .unwrap()
        .node
        .iter_mut()
        .find(|n| n.op_type == "Elu")
        .unwrap()
        .op_type = "Cos".into();
    let e = import_err(&m, &d);
    assert!(
        e.contains("\"/body/body.1/Elu\" (Cos)")
            && e.contains("operator Cos is not supported")
            && e.contains("Gemm"),
        "{e}"
    );

    // Softplus on the action path (the std output chosen as the action).
    let m = fixture_proto("mlp_actor");
    let e = import_err(
        &m,
        &ImportOptions {
            output: Some("std".into()),
            ..Default::default()
        },
    );
    assert!(e.contains("(Softplus)") && e.contains("std head"), "{e}");

    // A head with the wrong number of limits.
    let e = import_err(
        &m,
        &ImportOptions {
            head: HeadChoice::Tanh {
                low: vec![-1.0; 3],
                high: vec![1.0; 3],
            },
            ..Default::default()
        },
    );
    assert!(e.contains("--low/--high") && e.contains("2 outputs"), "{e}");

    // Not ONNX at all.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("junk.onnx");
    std::fs::write(&p, b"\xff\xff\xff not protobuf").unwrap();
    let e = import_file(&p, &d).unwrap_err().to_string();
    assert!(e.contains("junk.onnx: not an ONNX model"), "{e}");
}

#[test]
fn cli_imports_onnx_and_nnet_and_exports_onnx() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("model.json");
    let onnx = support::fixture("onnx/mlp_actor.onnx");
    let (code, stdout, stderr) = support::gpo(&[
        "import",
        "onnx",
        onnx.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--head",
        "tanh",
        "--low",
        "-2",
        "--high",
        "2",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("ignored (not on the path to the action)") && stdout.contains("Softplus"),
        "{stdout}"
    );
    let m = Model::load(&out).unwrap();
    assert_eq!(
        m.head,
        ActionHead::TanhGaussianMean {
            low: vec![-2.0; 2],
            high: vec![2.0; 2]
        }
    );
    // Existing output is kept without --force.
    let (code, _, stderr) = support::gpo(&[
        "import",
        "onnx",
        onnx.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(stderr.contains("already exists"), "{stderr}");
    // --head tanh without limits.
    let (code, _, stderr) = support::gpo(&[
        "import",
        "onnx",
        onnx.to_str().unwrap(),
        "--out",
        dir.path().join("x.json").to_str().unwrap(),
        "--head",
        "tanh",
    ]);
    assert_ne!(code, 0);
    assert!(stderr.contains("--low and --high"), "{stderr}");

    let back = dir.path().join("back.onnx");
    let (code, stdout, stderr) = support::gpo(&[
        "export",
        "--model",
        out.to_str().unwrap(),
        "--onnx",
        back.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("ONNX opset 13"), "{stdout}");
    let (again, _) = import_file(&back, &ImportOptions::default()).unwrap();
    assert_eq!(again, m);

    let nnet_out = dir.path().join("nnet.json");
    let nnet = support::fixture("onnx/small.nnet");
    let (code, stdout, stderr) = support::gpo(&[
        "import",
        "nnet",
        nnet.to_str().unwrap(),
        "--out",
        nnet_out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("obs_low = [-1.0, -1.0, -1.0]"), "{stdout}");
    let m = Model::load(&nnet_out).unwrap();
    assert_eq!(m.head, ActionHead::Identity { outputs: 2 });
}

#[test]
fn nnet_import_agrees_with_an_f64_reading_of_the_file() {
    // The file's own semantics in f64: normalise, ReLU layers, linear output, denormalise.
    let text = std::fs::read_to_string(support::fixture("onnx/small.nnet")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter(|l| !l.starts_with("//") && !l.trim().is_empty())
        .map(|l| {
            l.split(',')
                .filter(|s| !s.trim().is_empty())
                .map(|s| s.trim().parse().unwrap())
                .collect()
        })
        .collect();
    let sizes: Vec<usize> = rows[1].iter().map(|v| *v as usize).collect();
    let (mean, range) = (&rows[5], &rows[6]);
    let (m, _) = gpo_export::nnet::import_file(&support::fixture("onnx/small.nnet")).unwrap();
    let mut it = Interpreter::new(&m).unwrap();
    let steps = random_steps(3, 32, 5);
    let mut a = Agreement::default();
    for o in &steps.obs {
        let mut x: Vec<f64> = o
            .iter()
            .enumerate()
            .map(|(i, v)| (f64::from(*v) - mean[i]) / range[i])
            .collect();
        let mut at = 7;
        for k in 0..sizes.len() - 1 {
            let (cols, n) = (sizes[k], sizes[k + 1]);
            let w = &rows[at..at + n];
            let b = &rows[at + n..at + 2 * n];
            at += 2 * n;
            x = (0..n)
                .map(|r| {
                    let v: f64 = b[r][0] + (0..cols).map(|c| w[r][c] * x[c]).sum::<f64>();
                    if k + 2 < sizes.len() {
                        v.max(0.0)
                    } else {
                        v
                    }
                })
                .collect();
        }
        let want: Vec<f32> = x.iter().map(|v| (v * range[3] + mean[3]) as f32).collect();
        a.add(&it.act(o).unwrap().to_vec(), &want);
    }
    assert!(a.max_ulps <= tolerance("relu"), "{a:?}");
}

/// A graph written by hand with the patterns other exporters use: a `Constant`
/// node, `std + eps` as an `Add` of constants, `Sub`/`Div` normalisation with
/// a symmetric `Clip`, `Flatten` and `Reshape`, `MatMul` + `Add`, SiLU as
/// `Mul(x, Sigmoid(x))`, and a trailing `Max`/`Min` clamp or `ArgMax`.
fn hand_graph(tail: &str) -> proto::ModelProto {
    use gpo_export::onnx::proto::*;
    use gpo_export::onnx::{float_tensor, int64_tensor};
    let node = |op: &str, ins: &[&str], out: &str, attrs: Vec<AttributeProto>| NodeProto {
        input: ins.iter().map(|s| s.to_string()).collect(),
        output: vec![out.to_string()],
        name: format!("n_{out}"),
        op_type: op.into(),
        attribute: attrs,
        ..Default::default()
    };
    let t = |name: &str, dims: &[usize], v: &[f32]| float_tensor(name, dims, v);
    let mut nodes = vec![
        NodeProto {
            output: vec!["eps".into()],
            name: "eps".into(),
            op_type: "Constant".into(),
            attribute: vec![AttributeProto {
                name: "value_float".into(),
                r#type: attribute_type::FLOAT,
                f: 1e-3,
                ..Default::default()
            }],
            ..Default::default()
        },
        node("Add", &["std", "eps"], "std_eps", vec![]),
        node("Sub", &["obs", "mean"], "centred", vec![]),
        node("Div", &["centred", "std_eps"], "scaled", vec![]),
        node("Clip", &["scaled", "lo", "hi"], "clipped", vec![]),
        node("Flatten", &["clipped"], "flat", vec![]),
        node("Reshape", &["flat", "shape"], "reshaped", vec![]),
        node("MatMul", &["reshaped", "w1"], "mm", vec![]),
        node("Add", &["mm", "b1"], "h1", vec![]),
        node("Sigmoid", &["h1"], "sig", vec![]),
        node("Mul", &["h1", "sig"], "silu", vec![]),
        node(
            "Gemm",
            &["silu", "w2", "b2"],
            "y",
            vec![AttributeProto {
                name: "transB".into(),
                r#type: attribute_type::INT,
                i: 1,
                ..Default::default()
            }],
        ),
    ];
    match tail {
        "clamp" => {
            nodes.push(node("Max", &["y", "low"], "ymax", vec![]));
            nodes.push(node("Min", &["ymax", "high"], "out", vec![]));
        }
        _ => nodes.push(node(
            "ArgMax",
            &["y"],
            "out",
            vec![AttributeProto {
                name: "axis".into(),
                r#type: attribute_type::INT,
                i: 1,
                ..Default::default()
            }],
        )),
    }
    let vi = |name: &str, dims: &[i64]| ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto {
                elem_type: data_type::FLOAT,
                shape: Some(TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| Dimension {
                            dim_value: (*d).max(0),
                            dim_param: if *d < 0 {
                                "batch".into()
                            } else {
                                String::new()
                            },
                        })
                        .collect(),
                }),
            }),
        }),
        doc_string: String::new(),
    };
    ModelProto {
        ir_version: 8,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        producer_name: "hand".into(),
        graph: Some(GraphProto {
            node: nodes,
            name: "g".into(),
            initializer: vec![
                t("mean", &[3], &[0.5, -0.5, 0.0]),
                t("std", &[3], &[2.0, 0.5, 1.0]),
                t("lo", &[], &[-3.0]),
                t("hi", &[], &[3.0]),
                int64_tensor("shape", &[2], &[1, -1]),
                // [in = 3][out = 2].
                t("w1", &[3, 2], &[1.0, -1.0, 0.5, 0.25, -0.5, 2.0]),
                t("b1", &[2], &[0.1, -0.2]),
                t("w2", &[2, 2], &[1.0, 2.0, -1.0, 0.5]),
                t("b2", &[2], &[0.0, 0.3]),
                t("low", &[2], &[-1.0, -2.0]),
                t("high", &[2], &[1.0, 2.0]),
            ],
            input: vec![vi("obs", &[-1, 3])],
            output: vec![vi("out", &[-1, 2])],
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The hand graph in f64, before its tail.
fn hand_graph_f64(x: &[f32]) -> [f64; 2] {
    let (mean, std) = ([0.5, -0.5, 0.0], [2.0, 0.5, 1.0]);
    let eps = f64::from(1e-3f32);
    let s: Vec<f64> = (0..3)
        .map(|i| ((f64::from(x[i]) - mean[i]) / (std[i] + eps)).clamp(-3.0, 3.0))
        .collect();
    let w1 = [[1.0, 0.5, -0.5], [-1.0, 0.25, 2.0]];
    let b1 = [0.1f32 as f64, -0.2f32 as f64];
    let h: Vec<f64> = (0..2)
        .map(|o| {
            let v = b1[o] + (0..3).map(|i| w1[o][i] * s[i]).sum::<f64>();
            v / (1.0 + (-v).exp())
        })
        .collect();
    let w2 = [[1.0, 2.0], [-1.0, 0.5]];
    let b2 = [0.0, 0.3f32 as f64];
    [0, 1].map(|o| b2[o] + w2[o][0] * h[0] + w2[o][1] * h[1])
}

#[test]
fn hand_written_patterns_import_and_compute_what_they_say() {
    let dir = tempfile::tempdir().unwrap();
    for tail in ["clamp", "argmax"] {
        let p = dir.path().join(format!("{tail}.onnx"));
        std::fs::write(&p, hand_graph(tail).encode_to_vec()).unwrap();
        let (m, report) = import_file(&p, &ImportOptions::default()).unwrap();
        let types: Vec<&str> = m.layers.iter().map(|l| l.type_name()).collect();
        assert_eq!(types, ["normalize", "dense", "silu", "dense"], "{report:?}");
        let Layer::Normalize { clip, .. } = &m.layers[0] else {
            panic!()
        };
        assert_eq!(*clip, Some(3.0));
        let mut it = Interpreter::new(&m).unwrap();
        let mut a = Agreement::default();
        for o in random_steps(3, 64, 4).obs {
            let y = hand_graph_f64(&o);
            let got = it.head_input(&o).unwrap().to_vec();
            a.add(&got, &[y[0] as f32, y[1] as f32]);
            let act = it.act(&o).unwrap();
            match tail {
                "clamp" => assert_eq!(
                    act.to_vec(),
                    vec![got[0].clamp(-1.0, 1.0), got[1].clamp(-2.0, 2.0)]
                ),
                _ => assert_eq!(act.to_vec(), vec![if got[1] > got[0] { 1.0 } else { 0.0 }]),
            }
        }
        assert!(a.max_ulps <= tolerance("silu"), "{tail}: {a:?}");
        match tail {
            "clamp" => assert_eq!(
                m.head,
                ActionHead::GaussianMean {
                    low: vec![-1.0, -2.0],
                    high: vec![1.0, 2.0]
                }
            ),
            _ => assert_eq!(m.head, ActionHead::CategoricalArgmax { actions: 2 }),
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
    /// Damaged files are errors, never panics: byte flips and truncations of the fixtures.
    #[test]
    fn damaged_onnx_files_never_panic(which in 0usize..2, flips in proptest::collection::vec((0usize..9000, proptest::prelude::any::<u8>()), 0..8), cut in 0usize..9000) {
        let name = ["mlp_actor", "gru_actor"][which];
        let mut bytes = std::fs::read(support::fixture(&format!("onnx/{name}.onnx"))).unwrap();
        for (at, b) in flips {
            let n = bytes.len();
            bytes[at % n] ^= b;
        }
        bytes.truncate(cut.max(1));
        if let Ok(m) = proto::ModelProto::decode(bytes.as_slice()) {
            let _ = gpo_export::onnx::import::import(&m, Path::new("x.onnx"), "00", &ImportOptions::default());
        }
    }
}
