//! `gpo train`, `gpo eval`, `gpo tasks`, `gpo algos` behave as the command-line contract in docs/design.md says.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use support::gpo;

#[test]
fn tasks_and_algos_are_listed_one_per_line() {
    let (code, out, _) = gpo(&["tasks"]);
    assert_eq!(code, 0);
    let names: Vec<&str> = out
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    assert_eq!(names[..2], ["tigerdoor", "tigerdoor-alt"]);
    let mut want = vec![];
    for base in [
        "repeat-previous",
        "count-recall",
        "autoencode",
        "battleship",
        "noisy-position-cartpole",
    ] {
        for suffix in ["-easy", "-medium", "-hard"] {
            want.push(format!("{base}{suffix}"));
        }
    }
    for base in [
        "cartpole",
        "inverted-double-pendulum",
        "reacher",
        "swimmer",
        "hopper",
        "walker2d",
    ] {
        for suffix in ["", "-stateless", "-easy", "-medium", "-hard"] {
            want.push(format!("{base}{suffix}"));
        }
    }
    assert_eq!(names[2..], want);
    let (code, out, _) = gpo(&["algos"]);
    assert_eq!(code, 0);
    let names: Vec<&str> = out
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "ppo",
            "ppo-asym",
            "ppo-bc",
            "a2d",
            "advisor-co",
            "gpo-naive",
            "gpo-penalty",
            "gpo-clip",
            "gpo-ablation",
            "dagger",
            "ppo-bc-t",
            "advisor",
            "elf",
            "elf-asym",
            "l2t-ppo"
        ]
    );
    assert!(
        out.lines().all(|l| l.split_whitespace().count() > 3),
        "each with a description"
    );
}

#[test]
fn teacher_first_algorithms_train_from_a_ppo_teacher_on_the_full_task() {
    let t = tempfile::tempdir().unwrap();
    let dir = |name: &str| t.path().join(name).to_str().unwrap().to_owned();
    // The privileged teacher: PPO on the full-observation cart-pole, whose
    // observation is cartpole-hard's privileged state.
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "cartpole",
        "--algo",
        "ppo",
        "--steps",
        "4096",
        "--out",
        &dir("teacher"),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let teacher = format!("{}/checkpoint.json", dir("teacher"));
    for algo in [
        "dagger", "ppo-bc-t", "advisor", "elf", "elf-asym", "l2t-ppo",
    ] {
        let (code, stdout, err) = gpo(&[
            "train",
            "--task",
            "cartpole-hard",
            "--algo",
            algo,
            "--teacher",
            &teacher,
            "--steps",
            "8192",
            "--out",
            &dir(algo),
            "--quiet",
        ]);
        assert_eq!(code, 0, "{algo}: {err}");
        assert!(stdout.contains("learner return"), "{algo}: {stdout}");
        let metrics = std::fs::read_to_string(format!("{}/metrics.jsonl", dir(algo))).unwrap();
        let last: serde_json::Value =
            serde_json::from_str(metrics.lines().last().unwrap()).unwrap();
        // The KL between teacher and student is measured every iteration.
        let kl = last["kl"].as_f64().unwrap();
        assert!(kl.is_finite() && kl > 0.0, "{algo}: kl {kl}");
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(format!("{}/summary.json", dir(algo))).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["teacher_env_steps"], 4096, "{algo}: {summary}");
        assert!(
            summary["guider_return"].is_array(),
            "the teacher is evaluated"
        );
    }
    // DAgger's aggregated dataset is part of the checkpoint: half the run,
    // resumed, ends in the same bytes as the whole run.
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "cartpole-hard",
        "--algo",
        "dagger",
        "--teacher",
        &teacher,
        "--steps",
        "4096",
        "--out",
        &dir("dagger-half"),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = gpo(&[
        "train",
        "--resume",
        &dir("dagger-half"),
        "--steps",
        "8192",
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let whole = std::fs::read(format!("{}/checkpoint.json", dir("dagger"))).unwrap();
    let resumed = std::fs::read(format!("{}/checkpoint.json", dir("dagger-half"))).unwrap();
    assert!(
        whole == resumed,
        "a resumed DAgger run differs from an uninterrupted one"
    );
    let ckpt: serde_json::Value = serde_json::from_slice(&whole).unwrap();
    assert!(
        ckpt["state"]["dagger"]["inputs"].is_string(),
        "the checkpoint holds the aggregate"
    );
    // Without a teacher, with a teacher of another system, with one that
    // does not see the state, and with an algorithm that takes none.
    let cases: [(&[&str], &str); 4] = [
        (
            &["--task", "cartpole-hard", "--algo", "dagger"],
            "--teacher",
        ),
        (
            &[
                "--task",
                "inverted-double-pendulum-hard",
                "--algo",
                "dagger",
                "--teacher",
                &teacher,
            ],
            "another system",
        ),
        (
            &[
                "--task",
                "cartpole-hard",
                "--algo",
                "ppo",
                "--teacher",
                &teacher,
            ],
            "does not use a teacher",
        ),
        (
            &[
                "--task",
                "cartpole-hard",
                "--algo",
                "advisor",
                "--teacher",
                "/nonexistent/ckpt.json",
            ],
            "/nonexistent/ckpt.json",
        ),
    ];
    for (args, want) in cases {
        let mut full = vec!["train", "--steps", "2048", "--quiet", "--out"];
        let out = dir("refused");
        full.push(&out);
        full.extend_from_slice(args);
        let (code, _, err) = gpo(&full);
        assert_ne!(code, 0, "{args:?}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!t.path().join("refused/checkpoint.json").exists());
    }
    let partial = format!("{}/checkpoint.json", dir("dagger"));
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "cartpole-hard",
        "--algo",
        "dagger",
        "--teacher",
        &partial,
        "--steps",
        "2048",
        "--out",
        &dir("refused"),
        "--quiet",
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("task.obs_dim") || err.contains("guider"),
        "{err}"
    );
}

#[test]
fn train_writes_checkpoint_metrics_and_curves_then_eval_reads_them() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let (code, stdout, err) = gpo(&[
        "train",
        "--task",
        "tigerdoor",
        "--algo",
        "gpo-penalty",
        "--steps",
        "8192",
        "--seed",
        "2",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("learner return"), "{stdout}");
    let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = metrics
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 8, "8192 steps = 8 iterations of 16 × 64");
    for key in [
        "env_steps",
        "learner_return",
        "guider_return",
        "kl",
        "alpha",
        "steps_per_s",
        "losses/approx_kl",
        "losses/clipfrac",
        "losses/explained_variance",
        "gpo/kl_guider_learner",
        "gpo/alpha",
        "gpo/mask_frac",
    ] {
        assert!(lines[7].get(key).is_some(), "metrics.jsonl lacks {key}");
    }
    assert_eq!(lines[7]["env_steps"], 8192);
    let svg = std::fs::read_to_string(out.join("curves.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("learner") && svg.contains("guider"));
    // A second run into the same directory is refused rather than overwriting it.
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "tigerdoor",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--resume"), "{err}");

    let ckpt = out.join("checkpoint.json");
    let (code, stdout, err) = gpo(&[
        "eval",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--episodes",
        "500",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    for key in [
        "learner_return_mean",
        "learner_return_std",
        "guider_return_mean",
        "episodes",
    ] {
        assert!(v.get(key).is_some(), "eval --json lacks {key}: {v}");
    }
    assert_eq!(v["episodes"], 500);
    // The checkpoint is what `gpo export` reads.
    let (code, _, err) = gpo(&[
        "export",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--out",
        t.path().join("crate").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn bad_input_exits_2_and_names_it() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("x");
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "tigerdor",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("\"tigerdor\"") && err.contains("did you mean \"tigerdoor\""),
        "{err}"
    );
    let (code, _, err) = gpo(&[
        "train",
        "--algo",
        "gpo-clipp",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("gpo-clipp") && err.contains("did you mean \"gpo-clip\""),
        "{err}"
    );
    let cfg = t.path().join("c.toml");
    std::fs::write(&cfg, "learning_rate = 0.1\n").unwrap();
    let (code, _, err) = gpo(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("c.toml") && err.contains("learning_rate"),
        "{err}"
    );
    let bad = t.path().join("ckpt.json");
    std::fs::write(
        &bad,
        "{\"format\": \"gpo-checkpoint\", \"version\": 1, \"task\": 3}",
    )
    .unwrap();
    let (code, _, err) = gpo(&["eval", "--checkpoint", bad.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("ckpt.json"), "{err}");
    assert!(!out.exists(), "nothing written for bad input");
}

#[test]
fn noise_applies_to_simulated_tasks_only_and_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "tigerdoor",
        "--noise",
        "0.1",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("noise") && err.contains("tigerdoor"), "{err}");
    assert!(!out.join("checkpoint.json").exists());
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "cartpole-stateless",
        "--noise=-1",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("noise") && err.contains("-1"), "{err}");
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "cartpole-stateless",
        "--noise",
        "0.5",
        "--steps",
        "2048",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let ckpt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("checkpoint.json")).unwrap())
            .unwrap();
    assert_eq!(ckpt["config"]["noise"], 0.5);
    assert_eq!(ckpt["task"]["obs_dim"], 2);
    let (code, _, err) = gpo(&[
        "eval",
        "--checkpoint",
        out.join("checkpoint.json").to_str().unwrap(),
        "--episodes",
        "3",
    ]);
    assert_eq!(code, 0, "{err}");
}

/// A closed stdout (`gpo tasks | head -1`) ends the command quietly, as SIGPIPE would, instead of panicking.
#[test]
fn closed_stdout_is_not_a_panic() {
    use std::io::Read;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_gpo"))
        .arg("tasks")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read nothing and close the pipe at once.
    drop(child.stdout.take());
    let status = child.wait().unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        status.code() == Some(141) || status.code() == Some(0),
        "{status:?}: {err}"
    );
}
