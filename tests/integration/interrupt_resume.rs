//! Ctrl-C (SIGINT) and SIGTERM during `gpo train` write a checkpoint, say how to resume, and `--resume DIR` finishes bit-exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::gpo;

const STEPS: &str = "81920"; // 80 iterations of 1024 steps

fn train_args(out: &str) -> Vec<&str> {
    vec![
        "train",
        "--task",
        "tigerdoor",
        "--algo",
        "gpo-clip",
        "--seed",
        "3",
        "--steps",
        STEPS,
        "--checkpoint-every",
        "1000",
        "--quiet",
        "--out",
        out,
    ]
}

/// Starts a run, waits until it has logged a few iterations, sends `signal`,
/// and returns its exit code and stderr.
fn interrupt(out: &std::path::Path, signal: &str) -> (i32, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_gpo"))
        .args(train_args(out.to_str().unwrap()))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let metrics = out.join("metrics.jsonl");
    let start = Instant::now();
    while std::fs::read_to_string(&metrics).map_or(0, |s| s.lines().count()) < 3 {
        assert!(start.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(5));
    }
    let status = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn interrupted_runs_checkpoint_and_resume_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let straight = dir.path().join("straight");
    let (code, _, err) = gpo(&train_args(straight.to_str().unwrap()));
    assert_eq!(code, 0, "{err}");
    let reference = std::fs::read(straight.join("checkpoint.json")).unwrap();

    for signal in ["-INT", "-TERM"] {
        let run = dir.path().join(format!("run{signal}"));
        let (code, err) = interrupt(&run, signal);
        assert_eq!(code, 130, "{signal}: {err}");
        let resume = format!("gpo train --resume {}", run.display());
        assert!(
            err.contains("checkpoint written") && err.contains(&resume),
            "{err}"
        );
        assert!(
            !run.join("summary.json").exists(),
            "an interrupted run is not finished"
        );
        let ckpt = gpo_train::checkpoint::Checkpoint::load(&run.join("checkpoint.json")).unwrap();
        assert!(
            ckpt.state.iteration >= 3 && ckpt.state.iteration < 80,
            "{}",
            ckpt.state.iteration
        );

        let (code, _, err) = gpo(&["train", "--resume", run.to_str().unwrap(), "--quiet"]);
        assert_eq!(code, 0, "{err}");
        assert!(
            std::fs::read(run.join("checkpoint.json")).unwrap() == reference,
            "{signal}: the resumed run's final checkpoint differs from the uninterrupted one"
        );
        assert!(run.join("summary.json").exists());
        // Every iteration is logged once, in order, across the interruption.
        let iterations = support::metrics_iterations(&run.join("metrics.jsonl"));
        assert_eq!(iterations, (1..=80).collect::<Vec<_>>());
    }
}

#[test]
fn resume_names_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = gpo(&["train", "--resume", dir.path().to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(
        err.contains("no checkpoint to resume") && err.contains("--out"),
        "{err}"
    );
    // --resume takes the run's settings from its checkpoint: overrides are refused.
    let (code, _, err) = gpo(&["train", "--resume", "x", "--task", "tigerdoor"]);
    assert_eq!(code, 2);
    assert!(err.contains("--task") && err.contains("--resume"), "{err}");
}

/// Signals while a resumed run's start-up rewrites `metrics.jsonl` through
/// a temporary sibling: each of 5 attempts waits until the temporary exists, then
/// sends SIGINT twice. Every exit leaves no temporary file and a checkpoint
/// that loads (before, the default signal action left `.metrics.jsonl.tmp-…`).
#[test]
fn signals_during_start_up_leave_no_temporary_files() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let (code, _, err) = gpo(&[
        "train",
        "--task",
        "tigerdoor",
        "--algo",
        "gpo-clip",
        "--steps",
        "1024",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    // A long log makes the rewrite take a while.
    let line = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let first = line.lines().next().unwrap().to_string();
    let long: String = (0..50_000).map(|_| format!("{first}\n")).collect();
    std::fs::write(run.join("metrics.jsonl"), long).unwrap();
    let dotfiles = || -> Vec<String> {
        std::fs::read_dir(&run)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect()
    };
    let mut caught = 0;
    for attempt in 0..5 {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gpo"))
            .args([
                "train",
                "--resume",
                run.to_str().unwrap(),
                "--steps",
                "1000000",
                "--quiet",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let start = Instant::now();
        let seen = loop {
            if !dotfiles().is_empty() {
                break true;
            }
            if child.try_wait().unwrap().is_some() || start.elapsed() > Duration::from_secs(30) {
                break false;
            }
        };
        for _ in 0..2 {
            let _ = Command::new("kill")
                .args(["-INT", &child.id().to_string()])
                .status();
        }
        let out = child.wait_with_output().unwrap();
        if seen {
            caught += 1;
            assert_eq!(
                out.status.code(),
                Some(130),
                "attempt {attempt}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        assert!(
            dotfiles().is_empty(),
            "attempt {attempt}: left {:?}",
            dotfiles()
        );
        gpo_train::checkpoint::Checkpoint::load(&run.join("checkpoint.json")).unwrap();
    }
    assert!(
        caught >= 3,
        "only {caught} of 10 attempts signalled mid-write"
    );
}
