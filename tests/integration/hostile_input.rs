//! The reproducers of a hostile-input campaign, through the CLI: each is bad input that exits 2 with a message naming the field, the value and the limit, and never a panic, an abort or a silent run.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::Path;

use serde_json::Value;
use support::{gpo, train_small_policy};

/// `gpo config --check` of the default config with keys set to values (an
/// empty value drops the key's line).
fn check_with(dir: &Path, keys: &[(&str, &str)]) -> (i32, String) {
    let (code, default, err) = gpo(&["config", "--print-default", "--task", "cartpole-hard"]);
    assert_eq!(code, 0, "{err}");
    let mut text = String::new();
    let mut left: Vec<&(&str, &str)> = keys.iter().collect();
    for line in default.lines() {
        match left
            .iter()
            .position(|(k, _)| line.starts_with(&format!("{k} = ")))
        {
            Some(i) => {
                let (k, v) = left.remove(i);
                if !v.is_empty() {
                    text.push_str(&format!("{k} = {v}\n"));
                }
            }
            None => {
                text.push_str(line);
                text.push('\n');
            }
        }
    }
    for (k, v) in left {
        text.push_str(&format!("{k} = {v}\n"));
    }
    let path = dir.join(format!("{}.toml", keys[0].0));
    std::fs::write(&path, text).unwrap();
    let (code, _, err) = gpo(&["config", "--check", path.to_str().unwrap()]);
    (code, err)
}

#[test]
fn configs_that_used_to_panic_abort_or_run_for_ever_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let big = i64::MAX.to_string();
    let cases: [(&str, &str, &str); 12] = [
        ("clip_eps", "-1.0", "clip_eps = -1: must be in (0, 1)"),
        (
            "norm_clip",
            "-1.0",
            "norm_clip = -1: must be positive and finite",
        ),
        (
            "eval_episodes",
            &big,
            "eval_episodes = 9223372036854775807: must be at most 100000",
        ),
        (
            "num_envs",
            &big,
            "num_envs = 9223372036854775807: must be at most 65536",
        ),
        (
            "hidden",
            "[1000000000000]",
            "hidden = [1000000000000]: has a layer of width 1000000000000",
        ),
        (
            "num_envs",
            "1000000",
            "num_envs = 1000000: must be at most 65536",
        ),
        (
            "unroll",
            "1000000000",
            "unroll = 1000000000: must be at most 1000000",
        ),
        (
            "epochs",
            "1000000000",
            "epochs = 1000000000: must be at most 1000",
        ),
        ("unroll", "0", "unroll = 0: must be at least 1"),
        ("minibatches", "0", "minibatches = 0: must be at least 1"),
        (
            "hidden",
            "[40000, 40000]",
            "hidden = [40000, 40000]: the run would need about",
        ),
        (
            "unroll",
            "100000",
            "unroll = 100000 (with num_envs = 64): the run would need about",
        ),
    ];
    for (key, value, want) in cases {
        let (code, err) = check_with(dir.path(), &[(key, value)]);
        assert_eq!(code, 2, "{key} = {value}: {err}");
        assert!(err.contains(want), "{key} = {value}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let gru = "{ encoder = [32], gru = 1000000000, head = [32] }";
    let (code, err) = check_with(
        dir.path(),
        // cartpole-hard's default window goes with its history learner.
        &[
            ("memory", gru),
            ("learner", "\"gru\""),
            ("shared", "false"),
            ("history", ""),
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("gru at most 16384"), "{err}");
}

fn edit(path: &Path, f: impl FnOnce(&mut Value)) {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(path, serde_json::to_string(&v).unwrap()).unwrap();
}

/// A fresh small run's directory, copied for one edit.
fn edited_run(base: &Path, name: &str, f: impl FnOnce(&mut Value)) -> std::path::PathBuf {
    let dir = base.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    for entry in std::fs::read_dir(base.join("run")).unwrap() {
        let e = entry.unwrap();
        std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
    }
    edit(&dir.join("checkpoint.json"), f);
    dir
}

#[test]
fn checkpoints_that_disagree_with_themselves_are_refused_on_every_way_in() {
    let base = tempfile::tempdir().unwrap();
    let ckpt = train_small_policy(&base.path().join("run"));
    assert!(ckpt.exists());
    let resume = |dir: &Path| {
        gpo(&[
            "train",
            "--resume",
            dir.to_str().unwrap(),
            "--steps",
            "8192",
            "--quiet",
        ])
    };
    type Edit = fn(&mut Value);
    let cases: [(&str, Edit, &str); 7] = [
        ("unroll0", |v| v["config"]["unroll"] = 0.into(), "config: unroll = 0: must be at least 1"),
        ("minibatches0", |v| v["config"]["minibatches"] = 0.into(), "config: minibatches = 0: must be at least 1"),
        (
            "negated_row",
            |v| {
                // Negate the first weight row, as the campaign did.
                let row = &mut v["policy"]["learner"]["network"]["layers"][0]["weight"][0];
                for x in row.as_array_mut().unwrap() {
                    *x = (-x.as_f64().unwrap()).into();
                }
            },
            "policy: disagrees with state.agent (what training resumes from) at policy.learner.network.layers[0].weight[0]",
        ),
        (
            "short_adam",
            |v| {
                let m = v["state"]["adam"]["m"].as_array_mut().unwrap();
                m[0].as_array_mut().unwrap().pop();
            },
            "state.adam: parameter 0 has",
        ),
        (
            "iteration_max",
            |v| v["state"]["iteration"] = u64::MAX.into(),
            "state.iteration: is 18446744073709551615",
        ),
        (
            "damaged_env",
            |v| {
                let d = v["state"]["env"]["data"].as_str().unwrap();
                let first = if d.starts_with('A') { 'B' } else { 'A' };
                let flipped = format!("{first}{}", &d[1..]);
                v["state"]["env"]["data"] = flipped.into();
            },
            "state.env: has sha256",
        ),
        ("algo", |v| v["algo"] = "ppo".into(), "algo: is \"ppo\" but config.algo is \"gpo-clip\""),
    ];
    for (name, f, want) in cases {
        let dir = edited_run(base.path(), name, f);
        let before = std::fs::read(dir.join("checkpoint.json")).unwrap();
        let (code, _, err) = resume(&dir);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains(want), "{name}: {err}");
        // Refused before anything was written.
        assert_eq!(
            std::fs::read(dir.join("checkpoint.json")).unwrap(),
            before,
            "{name}"
        );
        let c = dir.join("checkpoint.json");
        let c = c.to_str().unwrap();
        for args in [
            vec!["eval", "--checkpoint", c, "--episodes", "2"],
            vec![
                "export",
                "--checkpoint",
                c,
                "--out",
                dir.join("ctl").to_str().unwrap(),
            ],
            vec![
                "rollout",
                "--checkpoint",
                c,
                "--episodes",
                "1",
                "--out",
                dir.join("r.mcap").to_str().unwrap(),
            ],
        ] {
            let (code, _, err) = gpo(&args);
            assert_eq!(code, 2, "{name} {}: {err}", args[0]);
            assert!(err.contains(want), "{name} {}: {err}", args[0]);
        }
        assert!(
            !dir.join("ctl").exists() && !dir.join("r.mcap").exists(),
            "{name}"
        );
    }
}

#[test]
fn a_log_with_a_lost_step_fails_replay_as_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = train_small_policy(&dir.path().join("run"));
    let log = dir.path().join("run.mcap");
    let (code, _, err) = gpo(&[
        "rollout",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--episodes",
        "2",
        "--encoding",
        "binary",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = gpo(&[
        "export",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--out",
        dir.path().join("ctl").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let model = dir.path().join("ctl/model.json");
    // Re-write the log without its third step, with mcap's own writer.
    let read = gpo_verify::log::read_log(&log).unwrap();
    let mut steps = read.steps.clone();
    steps.remove(2);
    let lossy = dir.path().join("lossy.mcap");
    let mut w = gpo_verify::log::LogWriter::create(&lossy, &read.meta, Default::default()).unwrap();
    for s in &steps {
        w.write(s).unwrap();
    }
    w.finish().unwrap();
    let (code, _, err) = gpo(&[
        "verify",
        "replay",
        "--log",
        lossy.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("message[2]") && err.contains("steps 2..3 are missing"),
        "{err}"
    );
}
