//! Host inference at batch 1, in one run: generated code vs the interpreter vs nalgebra `SMatrix` vs tract, for 2×64 and 2×256 tanh/ReLU MLPs and a GRU-128 step.
//!
//! `cargo bench --bench inference_host` (first run 10–25 minutes on 2
//! cores: it builds tract in release, twice). It writes the five models (17 inputs, 6
//! actions, tanh head over [−1, 1], seeded weights) as `model.json`, generates
//! their controller crates and their ONNX files under
//! `target/bench-inference/`, then builds and runs a release runner there
//! (`benches/inference_host/runner.rs`) that times every engine on the same
//! weights, interleaved in the same process, and prints the table (also
//! written to `target/bench-inference/results.md`). It does that twice: a
//! build for the x86-64 baseline (SSE2), then one with `-C
//! target-cpu=native` (`results-native.md`); each checks the generated
//! code's bits against the interpreter first. A separate runner, because
//! the generated crates do not exist until this step writes them.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::Command;

use gpo_export::codegen::{self, CodegenOptions, RuntimeDep};
use gpo_export::model::{ActionHead, Model, Provenance};
use gpo_export::network::Layer;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 17;
const ACT: usize = 6;

#[path = "../tests/support/mod.rs"]
mod support;
use support::random_dense as dense;

fn model(name: &str, layers: Vec<Layer>) -> Model {
    Model::new(
        Provenance {
            checkpoint_sha256: "0".repeat(64),
            task: format!("bench-{name}"),
            algo: "bench".into(),
            seed: 0,
            env_steps: 0,
        },
        OBS,
        layers,
        ActionHead::TanhGaussianMean {
            low: vec![-1.0; ACT],
            high: vec![1.0; ACT],
        },
    )
}

fn mlp(name: &str, width: usize, act: Layer, seed: u64) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    model(
        name,
        vec![
            dense(&mut rng, width, OBS),
            act.clone(),
            dense(&mut rng, width, width),
            act,
            dense(&mut rng, ACT, width),
        ],
    )
}

fn gru(name: &str, hidden: usize, seed: u64) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let s = 1.0 / (hidden as f32).sqrt();
    let mut m = |rows: usize, cols: usize| -> Vec<Vec<f32>> {
        (0..rows)
            .map(|_| (0..cols).map(|_| rng.gen_range(-s..s)).collect())
            .collect()
    };
    let (weight_ih, weight_hh) = (m(3 * hidden, OBS), m(3 * hidden, hidden));
    let (bias_ih, bias_hh) = (m(1, 3 * hidden).remove(0), m(1, 3 * hidden).remove(0));
    let head = dense(&mut ChaCha8Rng::seed_from_u64(seed + 1), ACT, hidden);
    model(
        name,
        vec![
            Layer::Gru {
                weight_ih,
                weight_hh,
                bias_ih,
                bias_hh,
            },
            head,
        ],
    )
}

fn run(cmd: &mut Command) {
    let status = cmd.status().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(status.success(), "{cmd:?} failed: {status}");
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` passes nothing to
    // run for: only build the models then.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = root.join("target/bench-inference");
    let models = [
        ("mlp64_tanh", mlp("mlp64_tanh", 64, Layer::Tanh, 1)),
        ("mlp64_relu", mlp("mlp64_relu", 64, Layer::Relu, 2)),
        ("mlp256_tanh", mlp("mlp256_tanh", 256, Layer::Tanh, 3)),
        ("mlp256_relu", mlp("mlp256_relu", 256, Layer::Relu, 4)),
        ("gru128", gru("gru128", 128, 5)),
    ];
    let runtime = root.join("runtime_nostd");
    for (name, m) in &models {
        let dir = out.join("crates").join(name);
        let generated = codegen::generate(
            m,
            &CodegenOptions {
                crate_name: format!("bench-{}", name.replace('_', "-")),
                runtime: RuntimeDep::Path(runtime.display().to_string()),
            },
        )
        .unwrap();
        codegen::write(&dir, &generated, true).unwrap();
        gpo_export::onnx::write::write_file(m, &out.join(format!("{name}.onnx")), true).unwrap();
    }
    if !std::env::args().any(|a| a == "--bench") {
        println!(
            "models written to {}; run with `cargo bench --bench inference_host`",
            out.display()
        );
        return;
    }
    let runner = out.join("runner");
    std::fs::create_dir_all(runner.join("src")).unwrap();
    let deps: String = models
        .iter()
        .map(|(name, _)| {
            format!(
                "bench-{} = {{ path = \"../crates/{name}\" }}\n",
                name.replace('_', "-")
            )
        })
        .collect();
    let manifest = format!(
        "[package]\nname = \"bench-inference-runner\"\nversion = \"0.0.0\"\nedition = \"2021\"\npublish = false\n\n\
         [workspace]\n\n[dependencies]\n{deps}\
         gpo-export = {{ path = \"{}\" }}\ngpo-runtime = {{ path = \"{}\" }}\n\
         nalgebra = \"0.33\"\ntract-onnx = \"0.21\"\n\n\
         [profile.release]\ncodegen-units = 1\nlto = \"thin\"\n",
        root.join("export").display(),
        runtime.display()
    );
    std::fs::write(runner.join("Cargo.toml"), manifest).unwrap();
    std::fs::write(
        runner.join("src/main.rs"),
        include_str!("inference_host/runner.rs"),
    )
    .unwrap();
    // The workspace's lock file, so tract's pins (kstring for this rustc) hold.
    std::fs::copy(root.join("Cargo.lock"), runner.join("Cargo.lock")).unwrap();
    // Two builds of the same runner: the x86-64 baseline (SSE2, the binary
    // that runs anywhere) and one for this CPU. Rust never contracts `a·b + c`
    // into an FMA, so wider vectors keep the bits (the runner checks them).
    let builds = [
        ("x86-64 baseline (SSE2)", "", "target", "results.md"),
        (
            "-C target-cpu=native",
            "-C target-cpu=native",
            "target-native",
            "results-native.md",
        ),
    ];
    for (label, rustflags, target_dir, file) in builds {
        println!("\n## {label}\n");
        let target: PathBuf = out.join(target_dir);
        run(Command::new(env!("CARGO"))
            .args(["run", "--release", "--quiet", "--manifest-path"])
            .arg(runner.join("Cargo.toml"))
            .env("CARGO_TARGET_DIR", &target)
            .env("RUSTFLAGS", rustflags)
            .arg("--")
            .arg(&out)
            .arg(file));
    }
}
