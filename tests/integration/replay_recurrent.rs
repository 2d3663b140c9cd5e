//! Replay of a recurrent (GRU) controller: state resets at every episode start, through the interpreter and the generated crate.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::Path;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use gpo_verify::log::{ActionKind, Driving, LogMeta, LogWriter, Reference, Step, WriterOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use support::{fixture, gpo};

/// Three episodes of random observations; actions from `model`, whose state
/// is reset at each episode start when `reset` is set.
fn write_log(model: &Model, path: &Path, reset: bool) {
    let mut interp = Interpreter::new(model).unwrap();
    let meta = LogMeta {
        model_sha256: model.sha256().unwrap(),
        task: "fixture-gru".into(),
        seed: 0,
        obs_dim: model.obs_dim,
        action_dim: 1,
        state_dim: None,
        action: ActionKind::Discrete,
        reference: Reference::BitExact,
        driving: Driving::Deterministic,
        dt: 1.0,
        writer: "replay_recurrent test".into(),
        source: "the interpreter on the golden GRU fixture".into(),
    };
    let mut w = LogWriter::create(path, &meta, WriterOptions::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut t = 0;
    for (episode, len) in [12u64, 30, 7].into_iter().enumerate() {
        if reset {
            interp.reset();
        }
        for step in 0..len {
            let obs: Vec<f32> = (0..model.obs_dim)
                .map(|_| rng.gen_range(-0.2..0.2))
                .collect();
            let action = interp.act(&obs).unwrap().to_vec();
            w.write(&Step {
                log_time: t,
                episode: episode as u64,
                step,
                obs,
                action,
                applied: None,
                state: None,
                reward: None,
                done: Some(step + 1 == len),
            })
            .unwrap();
            t += 1_000_000_000;
        }
    }
    w.finish().unwrap();
}

#[test]
fn gru_replay_resets_at_episode_boundaries() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let model_path = fixture("golden/gru/model.json");
    let model = Model::load(&model_path).unwrap();
    let ctl = d.join("gru");
    let (code, _, err) = gpo(&[
        "export",
        "--model",
        model_path.to_str().unwrap(),
        "--out",
        ctl.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let good = d.join("good.mcap");
    write_log(&model, &good, true);
    for args in [
        ["--model", model_path.to_str().unwrap()],
        ["--crate", ctl.to_str().unwrap()],
    ] {
        let (code, out, err) = gpo(&[
            &["verify", "replay", "--log", good.to_str().unwrap()][..],
            &args[..],
        ]
        .concat());
        assert_eq!(code, 0, "{out}\n{err}");
        assert!(out.contains("PASS: 49 steps, 3 episodes"), "{out}");
    }
    // Actions computed with the state carried across episodes are not what a
    // controller reset at each episode does: replay must see the difference.
    let carried = d.join("carried.mcap");
    write_log(&model, &carried, false);
    for args in [
        ["--model", model_path.to_str().unwrap()],
        ["--crate", ctl.to_str().unwrap()],
    ] {
        let (code, out, err) = gpo(&[
            &["verify", "replay", "--log", carried.to_str().unwrap()][..],
            &args[..],
        ]
        .concat());
        assert_eq!(code, 1, "{out}\n{err}");
        assert!(
            out.contains("episode 1"),
            "the first divergence is in the second episode: {out}"
        );
    }
}
