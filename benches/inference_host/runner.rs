//! Runner for `benches/inference_host.rs`: times each engine at batch 1 on the same weights, interleaved, and prints a table.
//!
//! Written into `target/bench-inference/runner/src/main.rs` and built in
//! release by the bench; its argument is that output directory. Each engine
//! is timed in rounds of calls (about 2 ms a round), rounds interleaved
//! across engines, and the median round is reported, so a burst of load on
//! this shared machine moves every engine alike. Ratios are against tract
//! in the same run. Before timing, the generated code's actions are checked
//! bit for bit against the interpreter's on every input, in whatever build
//! (target features) this runner was made with. Arguments: the output
//! directory, then the results file name (default `results.md`).

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use gpo_export::network::Layer;
use gpo_runtime::Policy;
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use tract_onnx::prelude::*;

const OBS: usize = 17;
const ACT: usize = 6;
const ROUNDS: usize = 31;

type Engine<'a> = Box<dyn FnMut(&[f32; OBS]) -> f32 + 'a>;

fn dense_of(layer: &Layer) -> (DMatrix<f32>, DVector<f32>) {
    let Layer::Dense { weight, bias } = layer else {
        panic!("not dense")
    };
    (
        DMatrix::from_fn(weight.len(), weight[0].len(), |r, c| weight[r][c]),
        DVector::from_column_slice(bias),
    )
}

fn smat<const R: usize, const C: usize>(m: &DMatrix<f32>) -> Box<SMatrix<f32, R, C>> {
    assert_eq!((m.nrows(), m.ncols()), (R, C));
    let mut s: Box<SMatrix<f32, R, C>> = Box::new(SMatrix::zeros());
    s.copy_from(m);
    s
}

/// The deployed head, `low + (high − low)·(tanh + 1)/2` with limits ±1, in std f32.
fn head(y: f32) -> f32 {
    -1.0 + 2.0 * (0.5 * (y.tanh() + 1.0))
}

/// The MLP in nalgebra `SMatrix` with std `f32::tanh` (what a user would write).
struct NaMlp<const H: usize> {
    w0: Box<SMatrix<f32, H, OBS>>,
    b0: SVector<f32, H>,
    w1: Box<SMatrix<f32, H, H>>,
    b1: SVector<f32, H>,
    w2: Box<SMatrix<f32, ACT, H>>,
    b2: SVector<f32, ACT>,
    tanh: bool,
}

impl<const H: usize> NaMlp<H> {
    fn new(m: &Model) -> Self {
        let (w0, b0) = dense_of(&m.layers[0]);
        let (w1, b1) = dense_of(&m.layers[2]);
        let (w2, b2) = dense_of(&m.layers[4]);
        NaMlp {
            w0: smat(&w0),
            b0: SVector::from_column_slice(b0.as_slice()),
            w1: smat(&w1),
            b1: SVector::from_column_slice(b1.as_slice()),
            w2: smat(&w2),
            b2: SVector::from_column_slice(b2.as_slice()),
            tanh: matches!(m.layers[1], Layer::Tanh),
        }
    }

    fn act(&self, x: &[f32; OBS]) -> SVector<f32, ACT> {
        let f = |v: f32| if self.tanh { v.tanh() } else { v.max(0.0) };
        let x = SVector::<f32, OBS>::from_column_slice(x);
        let h = (&*self.w0 * x + self.b0).map(f);
        let h = (&*self.w1 * h + self.b1).map(f);
        (&*self.w2 * h + self.b2).map(head)
    }
}

/// The GRU step in nalgebra `SMatrix`, PyTorch's gate order r, z, n.
struct NaGru<const H: usize, const G: usize> {
    wi: Box<SMatrix<f32, G, OBS>>,
    bi: SVector<f32, G>,
    wh: Box<SMatrix<f32, G, H>>,
    bh: SVector<f32, G>,
    wo: Box<SMatrix<f32, ACT, H>>,
    bo: SVector<f32, ACT>,
    h: SVector<f32, H>,
}

impl<const H: usize, const G: usize> NaGru<H, G> {
    fn new(m: &Model) -> Self {
        let Layer::Gru {
            weight_ih,
            weight_hh,
            bias_ih,
            bias_hh,
        } = &m.layers[0]
        else {
            panic!("not a GRU")
        };
        let mat = |w: &Vec<Vec<f32>>| DMatrix::from_fn(w.len(), w[0].len(), |r, c| w[r][c]);
        let (wo, bo) = dense_of(&m.layers[1]);
        NaGru {
            wi: smat(&mat(weight_ih)),
            bi: SVector::from_column_slice(bias_ih),
            wh: smat(&mat(weight_hh)),
            bh: SVector::from_column_slice(bias_hh),
            wo: smat(&wo),
            bo: SVector::from_column_slice(bo.as_slice()),
            h: SVector::zeros(),
        }
    }

    fn act(&mut self, x: &[f32; OBS]) -> SVector<f32, ACT> {
        let sig = |v: f32| 1.0 / (1.0 + (-v).exp());
        let x = SVector::<f32, OBS>::from_column_slice(x);
        let gi = &*self.wi * x + self.bi;
        let gh = &*self.wh * self.h + self.bh;
        for j in 0..H {
            let r = sig(gi[j] + gh[j]);
            let z = sig(gi[H + j] + gh[H + j]);
            let n = (gi[2 * H + j] + r * gh[2 * H + j]).tanh();
            self.h[j] = (1.0 - z) * n + z * self.h[j];
        }
        (&*self.wo * self.h + self.bo).map(head)
    }
}

/// tract's batch-1 `run()` on the exported ONNX file, recurrent state carried.
fn tract_engine<'a>(path: &Path, hidden: Option<usize>) -> Engine<'a> {
    let mut names = vec!["action".to_owned()];
    if hidden.is_some() {
        names.push("h_out_0".to_owned());
    }
    let model = tract_onnx::onnx()
        .model_for_path(path)
        .expect("onnx")
        .with_output_names(&names)
        .expect("outputs")
        .into_optimized()
        .expect("optimise")
        .into_runnable()
        .expect("runnable");
    let mut h = vec![0.0f32; hidden.unwrap_or(0)];
    Box::new(move |x: &[f32; OBS]| {
        let mut inputs: TVec<TValue> =
            tvec!(Tensor::from_shape(&[1, OBS], x).expect("obs").into());
        if hidden.is_some() {
            inputs.push(Tensor::from_shape(&[1, 1, h.len()], &h).expect("h").into());
        }
        let res = model.run(inputs).expect("run");
        if hidden.is_some() {
            h.copy_from_slice(res[1].as_slice::<f32>().expect("h_out"));
        }
        res[0].as_slice::<f32>().expect("action")[0]
    })
}

fn generated<'a, P: Policy<OBS, Action = [f32; ACT]> + 'a>(mut p: P) -> Engine<'a> {
    Box::new(move |x| p.act(x)[0])
}

fn interpreter<'a>(m: &Model) -> Engine<'a> {
    let mut i = Interpreter::new(m).expect("interpreter");
    Box::new(move |x| i.act(x).expect("act").to_vec()[0])
}

/// Median nanoseconds per call of each engine, rounds interleaved.
fn time(engines: &mut [(&str, Engine<'_>)], inputs: &[[f32; OBS]]) -> Vec<f64> {
    // Calls per round: about 2 ms of the slowest engine.
    let mut calls = Vec::new();
    for (_, e) in engines.iter_mut() {
        let t = Instant::now();
        for x in inputs.iter().cycle().take(200) {
            black_box(e(black_box(x)));
        }
        let per = t.elapsed().as_secs_f64() / 200.0;
        calls.push(((2e-3 / per) as usize).clamp(50, 200_000));
    }
    let mut samples = vec![Vec::new(); engines.len()];
    for _ in 0..ROUNDS {
        for (k, (_, e)) in engines.iter_mut().enumerate() {
            let t = Instant::now();
            for x in inputs.iter().cycle().take(calls[k]) {
                black_box(e(black_box(x)));
            }
            samples[k].push(t.elapsed().as_secs_f64() * 1e9 / calls[k] as f64);
        }
    }
    samples
        .into_iter()
        .map(|mut s| {
            s.sort_by(f64::total_cmp);
            s[s.len() / 2]
        })
        .collect()
}

fn main() {
    let out = PathBuf::from(std::env::args().nth(1).expect("output directory"));
    let load = |name: &str| {
        Model::load(&out.join("crates").join(name).join("model.json")).expect("model.json")
    };
    let onnx = |name: &str| out.join(format!("{name}.onnx"));
    // A fixed spread of observations, cycled.
    let inputs: Vec<[f32; OBS]> = (0..64)
        .map(|k| std::array::from_fn(|i| ((k * 31 + i * 17) % 97) as f32 / 24.0 - 2.0))
        .collect();
    let mut table = String::from(
        "| model | MACs | generated | interpreter | nalgebra SMatrix | tract | generated / tract |\n|---|---:|---:|---:|---:|---:|---:|\n",
    );
    let cases: Vec<(&str, Vec<(&str, Engine<'_>)>)> = vec![
        ("mlp64_tanh", {
            let m = load("mlp64_tanh");
            let na = NaMlp::<64>::new(&m);
            vec![
                ("generated", generated(bench_mlp64_tanh::Controller::new())),
                ("interpreter", interpreter(&m)),
                ("nalgebra", Box::new(move |x: &[f32; OBS]| na.act(x)[0])),
                ("tract", tract_engine(&onnx("mlp64_tanh"), None)),
            ]
        }),
        ("mlp64_relu", {
            let m = load("mlp64_relu");
            let na = NaMlp::<64>::new(&m);
            vec![
                ("generated", generated(bench_mlp64_relu::Controller::new())),
                ("interpreter", interpreter(&m)),
                ("nalgebra", Box::new(move |x: &[f32; OBS]| na.act(x)[0])),
                ("tract", tract_engine(&onnx("mlp64_relu"), None)),
            ]
        }),
        ("mlp256_tanh", {
            let m = load("mlp256_tanh");
            let na = NaMlp::<256>::new(&m);
            vec![
                ("generated", generated(bench_mlp256_tanh::Controller::new())),
                ("interpreter", interpreter(&m)),
                ("nalgebra", Box::new(move |x: &[f32; OBS]| na.act(x)[0])),
                ("tract", tract_engine(&onnx("mlp256_tanh"), None)),
            ]
        }),
        ("mlp256_relu", {
            let m = load("mlp256_relu");
            let na = NaMlp::<256>::new(&m);
            vec![
                ("generated", generated(bench_mlp256_relu::Controller::new())),
                ("interpreter", interpreter(&m)),
                ("nalgebra", Box::new(move |x: &[f32; OBS]| na.act(x)[0])),
                ("tract", tract_engine(&onnx("mlp256_relu"), None)),
            ]
        }),
        ("gru128", {
            let m = load("gru128");
            let mut na = NaGru::<128, 384>::new(&m);
            vec![
                ("generated", generated(bench_gru128::Controller::new())),
                ("interpreter", interpreter(&m)),
                ("nalgebra", Box::new(move |x: &[f32; OBS]| na.act(x)[0])),
                ("tract", tract_engine(&onnx("gru128"), Some(128))),
            ]
        }),
    ];
    for (name, mut engines) in cases {
        // Same bits as the interpreter on this build (whatever its target
        // features): both engines start fresh and see the same inputs.
        for (k, x) in inputs.iter().enumerate() {
            let (g, i) = ((engines[0].1)(x), (engines[1].1)(x));
            assert_eq!(g.to_bits(), i.to_bits(), "{name}, input {k}: generated {g} vs interpreter {i}");
        }
        let macs = gpo_export::report::ExportReport::new(&load(name))
            .expect("report")
            .macs;
        let ns = time(&mut engines, &inputs);
        let us = |v: f64| format!("{:.2} µs", v / 1e3);
        let line = format!(
            "| {name} | {macs} | {} | {} | {} | {} | {:.3} ({}) |\n",
            us(ns[0]),
            us(ns[1]),
            us(ns[2]),
            us(ns[3]),
            ns[0] / ns[3],
            speed_word(ns[0], ns[3])
        );
        print!("{line}");
        table += &line;
    }
    let file = std::env::args().nth(2).unwrap_or_else(|| "results.md".to_owned());
    std::fs::write(out.join(file), &table).expect("results file");
    println!("\n{table}");
}

/// "2.2× faster" or "1.05× slower": the generated code's time `ours` against
/// tract's `theirs`, in the direction that is true.
fn speed_word(ours: f64, theirs: f64) -> String {
    if ours <= theirs {
        format!("{:.1}× faster", theirs / ours)
    } else {
        format!("{:.2}× slower", ours / theirs)
    }
}
