//! `gpo sweep` expands a grid into jobs that run under a shell, GNU parallel's input format and a Slurm array script; `gpo report` merges the finished runs and lists the rest.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::process::Command;

use serde_json::Value;
use support::gpo;

fn sh(line: &str, env: &[(&str, &str)]) -> (i32, String) {
    let o = Command::new("bash")
        .args(["-c", line])
        .envs(env.iter().copied())
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr),
    )
}

#[test]
fn sweep_jobs_run_and_report_merges_them() {
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("sweep.toml");
    std::fs::write(
        dir.path().join("base.toml"),
        "eval_every = 1\neval_episodes = 20\n",
    )
    .unwrap();
    std::fs::write(
        &grid,
        "out = \"my runs\"\ntasks = [\"tigerdoor\"]\nalgos = [\"ppo\", \"gpo-clip\"]\nseeds = 3\nsteps = 2048\nconfig = \"base.toml\"\n\n[slurm]\npartition = \"cpu\"\ntime = \"00:10:00\"\n",
    )
    .unwrap();
    let (code, stdout, err) = gpo(&["sweep", "--grid", grid.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains("6 runs (1 tasks × 2 algorithms × 3 seeds)")
            && stdout.contains("parallel --jobs"),
        "{stdout}"
    );
    let out = dir.path().join("my runs");
    let jobs: Vec<String> = std::fs::read_to_string(out.join("jobs.txt"))
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    assert_eq!(jobs.len(), 6);
    assert!(
        jobs[0].contains("--algo ppo --seed 0") && jobs[5].contains("--algo gpo-clip --seed 2"),
        "{jobs:?}"
    );
    assert!(
        jobs[0].contains("'") && jobs[0].contains("--continue"),
        "paths with spaces are quoted: {}",
        jobs[0]
    );
    let slurm = std::fs::read_to_string(out.join("slurm.sh")).unwrap();
    for line in [
        "#SBATCH --array=0-5",
        "#SBATCH --partition=cpu",
        "#SBATCH --time=00:10:00",
        "#SBATCH --signal=B:TERM@120",
    ] {
        assert!(slurm.contains(line), "{line}:\n{slurm}");
    }

    // Jobs 0–3 as GNU parallel would (each line through a shell), job 4 as Slurm array index 4; job 5 never runs.
    for line in &jobs[..4] {
        let (code, out) = sh(line, &[]);
        assert_eq!(code, 0, "{line}: {out}");
    }
    let (code, log) = sh(
        &format!("bash '{}'", out.join("slurm.sh").display()),
        &[("SLURM_ARRAY_TASK_ID", "4")],
    );
    assert_eq!(code, 0, "{log}");
    assert!(out.join("tigerdoor/gpo-clip/seed-1/summary.json").is_file());
    // Re-running a finished job does nothing; a different configuration in its directory is refused.
    let before = std::fs::read(out.join("tigerdoor/ppo/seed-0/checkpoint.json")).unwrap();
    let (code, msg) = sh(&jobs[0], &[]);
    assert_eq!(code, 0, "{msg}");
    assert!(msg.contains("already finished"), "{msg}");
    assert_eq!(
        before,
        std::fs::read(out.join("tigerdoor/ppo/seed-0/checkpoint.json")).unwrap()
    );
    let (code, msg) = sh(&jobs[0].replace("--steps 2048", "--steps 4096"), &[]);
    assert_eq!(code, 2, "{msg}");
    assert!(
        msg.contains("another configuration") && msg.contains("total_steps: 2048 ≠ 4096"),
        "{msg}"
    );
    // An unfinished run: its summary is gone (as after an interrupt).
    std::fs::remove_file(out.join("tigerdoor/gpo-clip/seed-0/summary.json")).unwrap();

    let (code, stdout, err) = gpo(&["report", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("4 finished runs in 2 groups"), "{stdout}");
    assert!(
        err.contains("skipped") && err.contains("gpo-clip/seed-0"),
        "{err}"
    );
    assert!(
        err.contains("not started") && err.contains("gpo-clip/seed-2"),
        "{err}"
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    // The ppo row: the mean and sample sd of its three summaries, and a t-interval.
    let returns: Vec<f64> = (0..3)
        .map(|s| {
            let v: Value = serde_json::from_str(
                &std::fs::read_to_string(out.join(format!("tigerdoor/ppo/seed-{s}/summary.json")))
                    .unwrap(),
            )
            .unwrap();
            v["learner_return"][0].as_f64().unwrap()
        })
        .collect();
    let mean = returns.iter().sum::<f64>() / 3.0;
    let sd = (returns.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
    let half = 4.303 * sd / 3f64.sqrt();
    let row = format!(
        "| `ppo` | 3 | 2048 | {mean:.3} ± {sd:.3} | [{:.3}, {:.3}] |",
        mean - half,
        mean + half
    );
    assert!(md.contains(&row), "{row}\n{md}");
    assert!(
        md.contains("| `gpo-clip` | 1 | 2048 |") && md.contains("— (1 run)"),
        "{md}"
    );
    assert!(
        md.contains("## Not included")
            && md.contains("gpo train --resume")
            && md.contains("not started"),
        "{md}"
    );
    let svg = std::fs::read_to_string(out.join("report-tigerdoor.svg")).unwrap();
    assert!(svg.contains("ppo") && svg.contains("gpo-clip"));
}

#[test]
fn bad_grids_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("g.toml");
    for (text, needle) in [
        (
            "out = \"o\"\ntasks = [\"cartpole-hrad\"]\nalgos = [\"ppo\"]\nseeds = 1\n",
            "tasks[0]: unknown task \"cartpole-hrad\" (did you mean \"cartpole-hard\"?)",
        ),
        (
            "out = \"o\"\ntasks = [\"tigerdoor\"]\nalgos = [\"gpo-clp\"]\nseeds = 1\n",
            "algos[0]",
        ),
        (
            "out = \"o\"\ntasks = [\"tigerdoor\"]\nalgos = [\"ppo\"]\nseeds = 1\nsedes = 2\n",
            "sedes",
        ),
        (
            "out = \"o\"\ntasks = [\"tigerdoor\"]\nalgos = [\"ppo\"]\nseeds = []\n",
            "seeds",
        ),
    ] {
        std::fs::write(&grid, text).unwrap();
        let (code, _, err) = gpo(&["sweep", "--grid", grid.to_str().unwrap()]);
        assert_eq!(code, 2, "{text}");
        assert!(
            err.contains("g.toml") && err.contains(needle),
            "{needle}: {err}"
        );
    }
    assert!(
        !dir.path().join("o").exists(),
        "nothing is written for a bad grid"
    );
    let (code, _, err) = gpo(&["report", dir.path().to_str().unwrap()]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("no finished runs"), "{err}");
}
