//! Shared test support: the fixture generator and paths into `fixtures/`.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use gpo_export::checkpoint::{
    ActionSpace, Actor, CheckpointView, HeadParams, InputLayout, Normalizer, PolicySection,
    TaskInfo,
};
use gpo_export::network::{Layer, Network};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A dense layer `[out][inp]` with weights uniform in ±1.5/√inp and biases in ±0.2.
pub fn random_dense(rng: &mut ChaCha8Rng, out: usize, inp: usize) -> Layer {
    let s = 1.5 / (inp as f32).sqrt();
    Layer::Dense {
        weight: (0..out)
            .map(|_| (0..inp).map(|_| rng.gen_range(-s..s)).collect())
            .collect(),
        bias: (0..out).map(|_| rng.gen_range(-0.2..0.2)).collect(),
    }
}

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `fixtures/…`.
pub fn fixture(rel: &str) -> PathBuf {
    root().join("fixtures").join(rel)
}

/// Whether goldens should be rewritten instead of compared.
pub fn update_golden() -> bool {
    std::env::var_os("UPDATE_GOLDEN").is_some_and(|v| v == "1")
}

fn dense(rng: &mut ChaCha8Rng, din: usize, dout: usize) -> Layer {
    // U(−√(3/din), √(3/din)): unit-variance pre-activations for unit inputs.
    let a = (3.0 / din as f32).sqrt();
    Layer::Dense {
        weight: (0..dout)
            .map(|_| (0..din).map(|_| rng.gen_range(-a..a)).collect())
            .collect(),
        bias: (0..dout).map(|_| rng.gen_range(-0.1..0.1)).collect(),
    }
}

fn gru(rng: &mut ChaCha8Rng, din: usize, h: usize) -> Layer {
    let a = 1.0 / (h as f32).sqrt(); // PyTorch's default init range
    let mut m = |rows: usize, cols: usize| -> Vec<Vec<f32>> {
        (0..rows)
            .map(|_| (0..cols).map(|_| rng.gen_range(-a..a)).collect())
            .collect()
    };
    let (weight_ih, weight_hh) = (m(3 * h, din), m(3 * h, h));
    let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.gen_range(-a..a)).collect() };
    Layer::Gru {
        weight_ih,
        weight_hh,
        bias_ih: v(3 * h),
        bias_hh: v(3 * h),
    }
}

fn normalizer(rng: &mut ChaCha8Rng, n: usize, clip: Option<f64>) -> Normalizer {
    Normalizer {
        mean: (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect(),
        var: (0..n).map(|_| rng.gen_range(0.25..4.0)).collect(),
        count: 1000.0,
        eps: 1e-8,
        clip,
    }
}

/// Fixture (a): one network shared by guider and learner, input `[s (4), o (8), indicator]`,
/// a clip-free normaliser, 13→64 tanh →64 tanh →4 (`loc`, `raw_scale` for 2 actions).
pub fn mlp_checkpoint() -> CheckpointView {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6770_6f01);
    let (s, o) = (4, 8);
    CheckpointView {
        format: "gpo-checkpoint".into(),
        version: 1,
        task: TaskInfo {
            name: "fixture-shared-mlp".into(),
            obs_dim: o,
            state_dim: s,
            action: ActionSpace::Continuous {
                low: vec![-2.0, -0.5],
                high: vec![2.0, 1.5],
            },
            // Named, so the golden crate shows OBS_NAMES and ACTION_NAMES.
            obs_names: (0..o).map(|i| format!("o{i} (m)")).collect(),
            action_names: vec![
                "left wheel torque (N·m)".into(),
                "right wheel torque (N·m)".into(),
            ],
        },
        algo: "gpo-clip".into(),
        seed: 7,
        env_steps: 0,
        policy: PolicySection {
            learner_input: InputLayout::Shared {
                guider_indicator: 1.0,
                learner_indicator: 0.0,
            },
            learner: Actor {
                normalizer: Some(normalizer(&mut rng, s + o + 1, None)),
                network: Network {
                    input_dim: s + o + 1,
                    layers: vec![
                        dense(&mut rng, s + o + 1, 64),
                        Layer::Tanh,
                        dense(&mut rng, 64, 64),
                        Layer::Tanh,
                        dense(&mut rng, 64, 4),
                    ],
                },
            },
            guider: None,
            head: HeadParams::TanhGaussian { min_scale: 0.001 },
            history: None,
        },
    }
}

/// Fixture (b): separate networks; the learner is recurrent on `o (6)`:
/// normalise (clip 5) → 6→32 leaky_relu(0.01) → GRU 16 → 16→3 logits.
pub fn gru_checkpoint() -> CheckpointView {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6770_6f02);
    let (s, o) = (3, 6);
    CheckpointView {
        format: "gpo-checkpoint".into(),
        version: 1,
        task: TaskInfo {
            name: "fixture-gru".into(),
            obs_dim: o,
            state_dim: s,
            action: ActionSpace::Discrete { n: 3 },
            obs_names: vec![],
            action_names: vec![],
        },
        algo: "gpo-penalty".into(),
        seed: 11,
        env_steps: 0,
        policy: PolicySection {
            learner_input: InputLayout::Direct,
            learner: Actor {
                normalizer: Some(normalizer(&mut rng, o, Some(5.0))),
                network: Network {
                    input_dim: o,
                    layers: vec![
                        dense(&mut rng, o, 32),
                        Layer::LeakyRelu { alpha: 0.01 },
                        gru(&mut rng, 32, 16),
                        dense(&mut rng, 16, 3),
                    ],
                },
            },
            guider: Some(Actor {
                normalizer: None,
                network: Network {
                    input_dim: s + o,
                    layers: vec![
                        dense(&mut rng, s + o, 16),
                        Layer::Tanh,
                        dense(&mut rng, 16, 3),
                    ],
                },
            }),
            head: HeadParams::Categorical,
            history: None,
        },
    }
}

/// Fixture (c): a history learner, separate networks: the learner reads
/// the last 3 observations `o (2)` stacked oldest first (`[6]`), a
/// clip-free normaliser (folded), 6→16 relu → 16→2 (`loc`, `raw_scale` of 1 action).
pub fn history_checkpoint() -> CheckpointView {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6770_6f03);
    let (s, o, k) = (4, 2, 3);
    CheckpointView {
        format: "gpo-checkpoint".into(),
        version: 1,
        task: TaskInfo {
            name: "fixture-history".into(),
            obs_dim: o,
            state_dim: s,
            action: ActionSpace::Continuous {
                low: vec![-1.0],
                high: vec![1.0],
            },
            obs_names: vec!["x (m)".into(), "theta (rad)".into()],
            action_names: vec!["cart force (1 = 10 N)".into()],
        },
        algo: "gpo-clip".into(),
        seed: 13,
        env_steps: 0,
        policy: PolicySection {
            learner_input: InputLayout::Direct,
            learner: Actor {
                normalizer: Some(normalizer(&mut rng, k * o, None)),
                network: Network {
                    input_dim: k * o,
                    layers: vec![
                        dense(&mut rng, k * o, 16),
                        Layer::Relu,
                        dense(&mut rng, 16, 2),
                    ],
                },
            },
            guider: None,
            head: HeadParams::TanhGaussian { min_scale: 0.001 },
            history: Some(k),
        },
    }
}

/// The fixtures: (name, checkpoint).
pub fn fixtures() -> Vec<(&'static str, CheckpointView)> {
    vec![
        ("mlp", mlp_checkpoint()),
        ("gru", gru_checkpoint()),
        ("history", history_checkpoint()),
    ]
}

/// The checkpoint file bytes of a fixture, with a note on how it was made.
pub fn checkpoint_bytes(view: &CheckpointView) -> Vec<u8> {
    let mut value = serde_json::to_value(view).unwrap();
    value.as_object_mut().unwrap().insert(
        "fixture".into(),
        "made by tests/support/mod.rs; regenerate with UPDATE_GOLDEN=1 cargo test --test golden"
            .into(),
    );
    let mut out = serde_json::to_vec_pretty(&value).unwrap();
    out.push(b'\n');
    out
}

/// Path of a fixture's checkpoint.
pub fn checkpoint_path(name: &str) -> PathBuf {
    fixture(&format!("checkpoints/{name}.json"))
}

/// Path of a fixture's golden crate.
pub fn golden_dir(name: &str) -> PathBuf {
    fixture(&format!("golden/{name}"))
}

/// The golden MLP (`fixtures/golden/mlp/model.json`) quantised to int8 with
/// scales calibrated on the firmware's observation box, `[−4, 4]^8` (its
/// corners and 4000 uniform draws, seed 1): `fixtures/golden/mlp-int8`.
pub fn quantized_mlp() -> gpo_export::qmodel::QModel {
    let model = gpo_export::model::Model::load(&golden_dir("mlp").join("model.json")).unwrap();
    let d = model.obs_dim;
    let obs = gpo_export::quantize::box_observations(&vec![-4.0; d], &vec![4.0; d], 4000, 1);
    gpo_export::quantize::quantize(
        &model,
        &obs,
        "box [-4, 4]^8: corners and 4000 uniform draws, seed 1",
    )
    .unwrap()
}

/// The golden history controller (`fixtures/golden/history/model.json`, a
/// window of 3 observations of 2) quantised to int8 with scales calibrated
/// on windows from `[−4, 4]^2` in every slot (the stacked box's corners and
/// 4000 uniform draws, seed 1): `fixtures/golden/history-int8`.
pub fn quantized_history() -> gpo_export::qmodel::QModel {
    let model = gpo_export::model::Model::load(&golden_dir("history").join("model.json")).unwrap();
    let d = model.input_dim();
    let obs = gpo_export::quantize::box_observations(&vec![-4.0; d], &vec![4.0; d], 4000, 1);
    gpo_export::quantize::quantize(
        &model,
        &obs,
        "box [-4, 4]^2 in each of the 3 window slots: corners and 4000 uniform draws, seed 1",
    )
    .unwrap()
}

/// Every file under `dir`, as relative paths, sorted.
pub fn list_files(dir: &Path) -> Vec<PathBuf> {
    fn walk(base: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.push(p.strip_prefix(base).unwrap().to_owned());
            }
        }
    }
    let mut out = vec![];
    if dir.exists() {
        walk(dir, dir, &mut out);
    }
    out.sort();
    out
}

/// Runs the `gpo` binary; returns (exit code, stdout, stderr).
pub fn gpo(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gpo"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// Runs `python3 SCRIPT ARGS…` for a cross-check against an independent
/// reader; returns its stdout, or `None` (after saying so) when Python or its
/// packages are missing — unless `GPO_REQUIRE_PYTHON_CHECKS` is set, as CI
/// sets it, which makes that a failure.
pub fn python(script: &Path, args: &[&Path], packages: &str) -> Option<Vec<u8>> {
    let out = std::process::Command::new("python3")
        .arg(script)
        .args(args)
        .output();
    let why = match out {
        Ok(o) if o.status.success() => return Some(o.stdout),
        Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
        Err(e) => e.to_string(),
    };
    assert!(
        std::env::var_os("GPO_REQUIRE_PYTHON_CHECKS").is_none(),
        "python3 {} failed: {why}",
        script.display()
    );
    eprintln!("skipped (pip install {packages} to run it): {why}");
    None
}

/// Whether the thumbv7em target and QEMU are here for a firmware stage. Where
/// they are not, tests skip their firmware assertions saying so — unless
/// `GPO_REQUIRE_FIRMWARE` is set, as CI sets it, which makes that a failure.
pub fn firmware_available() -> bool {
    firmware_available_for(gpo_verify::firmware::Core::M4F)
}

/// [`firmware_available`] for `core`'s target.
pub fn firmware_available_for(core: gpo_verify::firmware::Core) -> bool {
    let missing = if !gpo_verify::firmware::target_installed_for(core) {
        format!("rustup target add {}", core.target())
    } else {
        match gpo_verify::firmware::qemu() {
            Ok(_) => return true,
            Err(e) => e.to_string(),
        }
    };
    assert!(
        std::env::var_os("GPO_REQUIRE_FIRMWARE").is_none(),
        "GPO_REQUIRE_FIRMWARE is set but the firmware tools are missing: {missing}"
    );
    eprintln!("firmware assertions skipped: {missing}");
    false
}

/// `gpo train` of a small GPO-clip cartpole-hard policy with an MLP learner
/// on the current observation (2 inputs; 4096 steps, seed 3, a few seconds)
/// into `out`; returns its checkpoint path.
pub fn train_small_policy(out: &Path) -> PathBuf {
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "cartpole-hard",
        "--learner",
        "mlp",
        "--algo",
        "gpo-clip",
        "--steps",
        "4096",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    out.join("checkpoint.json")
}

/// The `iteration` of every line of a run's `metrics.jsonl`, in file order.
pub fn metrics_iterations(path: &Path) -> Vec<u64> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["iteration"]
                .as_u64()
                .unwrap()
        })
        .collect()
}
