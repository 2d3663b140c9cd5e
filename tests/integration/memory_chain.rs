//! GRU learners through the whole chain from the CLI: train on a memory task, export, replay bit-exactly, certify action limits one step at a time.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::Path;

use gpo_export::model::Model;
use gpo_export::network::Layer;
use support::gpo;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `gpo train` then `gpo export`; returns the exported model.
fn train_and_export(dir: &Path, task: &str, extra: &[&str]) -> Model {
    let run = dir.join("run");
    let mut args = vec![
        "train",
        "--task",
        task,
        "--algo",
        "gpo-clip",
        "--steps",
        "4096",
        "--seed",
        "1",
        "--out",
        s(&run),
        "--quiet",
    ];
    args.extend(extra);
    let (code, out, err) = gpo(&args);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("learner return"), "{out}");
    let (code, out, err) = gpo(&[
        "export",
        "--checkpoint",
        s(&run.join("checkpoint.json")),
        "--out",
        s(&dir.join("ctl")),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("controller state"), "{out}");
    let model = Model::load(&dir.join("ctl/model.json")).unwrap();
    assert!(
        model.layers.iter().any(|l| matches!(l, Layer::Gru { .. })),
        "the exported learner has no GRU layer"
    );
    // The generated controller keeps its state in the `Controller` value.
    let lib = std::fs::read_to_string(dir.join("ctl/src/lib.rs")).unwrap();
    assert!(lib.contains("fn reset"), "{lib}");
    model
}

/// `gpo rollout` of `episodes` episodes, then replay through the model and
/// through the generated crate (built by the harness).
fn rollout_and_replay(dir: &Path, episodes: &str) {
    let log = dir.join("run.mcap");
    let (code, _, err) = gpo(&[
        "rollout",
        "--checkpoint",
        s(&dir.join("run/checkpoint.json")),
        "--episodes",
        episodes,
        "--out",
        s(&log),
    ]);
    assert_eq!(code, 0, "{err}");
    for how in ["--model", "--crate"] {
        let target = if how == "--model" {
            dir.join("ctl/model.json")
        } else {
            dir.join("ctl")
        };
        let (code, out, err) = gpo(&["verify", "replay", "--log", s(&log), how, s(&target)]);
        assert_eq!(code, 0, "{how}: {out}{err}");
        assert!(
            out.contains(&format!("{episodes} episodes, bit-exact")),
            "{how}: {out}"
        );
    }
}

/// `gpo verify bounds` of `DIR/ctl/model.json` against `DIR/spec.toml`.
fn bounds(dir: &Path, extra: &[&str]) -> (i32, String, String) {
    let (model, spec) = (dir.join("ctl/model.json"), dir.join("spec.toml"));
    let mut args = vec!["verify", "bounds", "--model", s(&model), "--spec", s(&spec)];
    args.extend(extra);
    gpo(&args)
}

#[test]
fn a_gru_learner_on_repeat_previous_trains_exports_and_replays_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let model = train_and_export(dir.path(), "repeat-previous-easy", &[]);
    assert_eq!(model.obs_dim, 4);
    // Several 51-step episodes: the controller must reset between them.
    rollout_and_replay(dir.path(), "4");
    // A discrete controller has no action limits to certify; the error says so.
    std::fs::write(
        dir.path().join("spec.toml"),
        "[[property]]\naction = 0\nlimits = [0, 3]\nobs_low = [0, 0, 0, 0]\nobs_high = [1, 1, 1, 1]\n",
    )
    .unwrap();
    let (code, _, err) = bounds(dir.path(), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("discrete"), "{err}");
}

#[test]
fn a_continuous_gru_controller_is_certified_one_step_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("gru.toml");
    std::fs::write(
        &cfg,
        "shared = false\nmemory = { encoder = [16], gru = 16, head = [16] }\n",
    )
    .unwrap();
    train_and_export(dir.path(), "cartpole-hard", &["--config", s(&cfg)]);
    rollout_and_replay(dir.path(), "3");
    // The trainer's own f64 GRU, stepped through whole episodes, agrees with
    // the frozen f32 controller within the default tolerance for such logs.
    let trainer_log = dir.path().join("trainer.mcap");
    let (code, _, err) = gpo(&[
        "rollout",
        "--checkpoint",
        s(&dir.path().join("run/checkpoint.json")),
        "--episodes",
        "3",
        "--policy",
        "trainer",
        "--out",
        s(&trainer_log),
    ]);
    assert_eq!(code, 0, "{err}");
    let model = dir.path().join("ctl/model.json");
    let (code, out, err) = gpo(&[
        "verify",
        "replay",
        "--log",
        s(&trainer_log),
        "--model",
        s(&model),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("PASS") && out.contains("1e-5"), "{out}");
    // The tanh head alone keeps the force inside [-1, 1]; the bounds must
    // prove a tighter limit for every h ∈ [-1, 1]^H, and not prove one that
    // the logged actions already break.
    std::fs::write(
        dir.path().join("spec.toml"),
        "[[property]]\nname = \"within limits\"\naction = 0\nlimits = [-0.95, 0.95]\nbox_from_log = \"run.mcap\"\nmargin = 0.1\n\n\
         [[property]]\nname = \"near zero\"\naction = 0\nlimits = [-1e-6, 1e-6]\nbox_from_log = \"run.mcap\"\nmargin = 0.1\n\n\
         [options]\nmethods = [\"ibp\", \"crown\", \"lp\", \"attack\"]\n",
    )
    .unwrap();
    let cert = dir.path().join("cert.json");
    let (code, out, err) = bounds(dir.path(), &["--json", s(&cert)]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(out.contains("1 of 2 properties certified"), "{out}");
    let c: serde_json::Value = serde_json::from_slice(&std::fs::read(&cert).unwrap()).unwrap();
    let text = c.to_string();
    assert!(
        text.contains("within limits") && text.contains("near zero"),
        "{text}"
    );
    let props = c["properties"].as_array().unwrap();
    assert_eq!(props[0]["status"], "certified", "{}", props[0]);
    assert_eq!(props[0]["hidden_box"], serde_json::json!([-1.0, 1.0]));
    // A near-constant force is refuted by a point that the interpreter,
    // run from a fresh state, confirms (or left open within the budget).
    assert!(
        props[1]["status"] == "violated" || props[1]["status"] == "unknown",
        "{}",
        props[1]
    );
}
