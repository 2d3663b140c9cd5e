//! Regenerates `docs/results/precision/`: learner returns of two builds of `gpo` on the same seeds, the quality gate for a change in the training arithmetic.
//!
//! `cargo run --release --example precision -- LABEL=GPO_BINARY LABEL=GPO_BINARY [SEEDS]`
//! (default 5 seeds). For example the f64 networks of commit 2aeebd0 against
//! the f32 ones after it:
//!
//! ```text
//! git worktree add /tmp/base 2aeebd0 && (cd /tmp/base && cargo build --release --bin gpo)
//! cargo build --release --bin gpo
//! cargo run --release --example precision -- f64=/tmp/base/target/release/gpo f32=target/release/gpo
//! ```
//!
//! Each build trains `gpo-clip` with the task defaults (`gpo train --task T
//! --seed S`) on TigerDoor, `cartpole-hard` and `repeat-previous-easy` (a
//! memory task with the GRU learner). Every finished run's `summary.json`
//! is cached under `docs/results/precision/runs/LABEL/TASK/SEED/`, so the
//! comparison spans sittings; delete a run's folder to train it again.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use gpo_report::stats::Summary;

/// The tasks of the gate, as the issue that asked for it names them.
const TASKS: [&str; 3] = ["tigerdoor", "cartpole-hard", "repeat-previous-easy"];

const OUT: &str = "docs/results/precision";

/// `(learner return, deterministic learner return, env steps)` of a run, training it if not cached.
fn run(label: &str, bin: &Path, task: &str, seed: u64) -> (f64, f64, u64) {
    let dir = PathBuf::from(OUT)
        .join("runs")
        .join(label)
        .join(task)
        .join(seed.to_string());
    let summary = dir.join("summary.json");
    if !summary.exists() {
        eprintln!("training {label} {task} seed {seed}");
        let tmp = dir.with_extension("partial");
        let _ = std::fs::remove_dir_all(&tmp);
        let status = Command::new(bin)
            .args(["train", "--algo", "gpo-clip", "--task", task])
            .args(["--seed", &seed.to_string()])
            .arg("--out")
            .arg(&tmp)
            .status()
            .expect("run gpo");
        assert!(status.success(), "{label} {task} seed {seed}: {status}");
        std::fs::create_dir_all(&dir).unwrap();
        // Only the summary is kept: checkpoints and curves are large.
        std::fs::rename(tmp.join("summary.json"), &summary).unwrap();
        std::fs::remove_dir_all(&tmp).unwrap();
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    (
        v["learner_return"][0].as_f64().unwrap(),
        v["learner_return_deterministic"][0].as_f64().unwrap(),
        v["env_steps"].as_u64().unwrap(),
    )
}

fn cell(v: &[f64]) -> String {
    let s = Summary::of(v);
    match s.ci95 {
        Some(h) => format!("{:.3} ± {:.3}", s.mean, h),
        None => format!("{:.3}", s.mean),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let builds: Vec<(String, PathBuf)> = args
        .iter()
        .filter_map(|a| a.split_once('='))
        .map(|(l, b)| (l.to_owned(), PathBuf::from(b)))
        .collect();
    assert!(
        builds.len() == 2,
        "usage: precision LABEL=GPO_BINARY LABEL=GPO_BINARY [SEEDS]"
    );
    let seeds: u64 = args
        .iter()
        .find(|a| !a.contains('='))
        .map_or(5, |s| s.parse().expect("SEEDS"));
    let mut md = String::new();
    writeln!(
        md,
        "# Training arithmetic: {} against {}\n\n\
         Regenerate: `cargo run --release --example precision -- {}` (runs cached in \
         `{OUT}/runs/`; see the example's header for building both binaries).\n\n\
         `gpo-clip` with each task's defaults (`gpo train --algo gpo-clip --task TASK --seed S`, \
         seeds 0..{seeds}), the same seeds for both builds. Cells: the learner's mean evaluation \
         return over seeds ± the 95 % t-interval of that mean (sample sd, n − 1); each seed's \
         return is the mean over the evaluation episodes `gpo train` ends with. The last \
         column is the difference of the means with the interval of the difference \
         (Welch, conservatively with n − 1 = {} degrees of freedom).\n",
        builds[1].0,
        builds[0].0,
        builds
            .iter()
            .map(|(l, b)| format!("{l}={}", b.display()))
            .collect::<Vec<_>>()
            .join(" "),
        seeds - 1,
    )
    .unwrap();
    writeln!(
        md,
        "| task | env steps | {a} sampled | {b} sampled | {a} greedy | {b} greedy | {b} − {a} (sampled) |\n|---|---:|---:|---:|---:|---:|---:|",
        a = builds[0].0,
        b = builds[1].0
    )
    .unwrap();
    for task in TASKS {
        let per: Vec<Vec<(f64, f64, u64)>> = builds
            .iter()
            .map(|(l, b)| (0..seeds).map(|s| run(l, b, task, s)).collect())
            .collect();
        let sampled: Vec<Vec<f64>> = per
            .iter()
            .map(|r| r.iter().map(|x| x.0).collect())
            .collect();
        let greedy: Vec<Vec<f64>> = per
            .iter()
            .map(|r| r.iter().map(|x| x.1).collect())
            .collect();
        let (a, b) = (Summary::of(&sampled[0]), Summary::of(&sampled[1]));
        let n = seeds as f64;
        let se = (a.sd.powi(2) / n + b.sd.powi(2) / n).sqrt();
        // t_{0.975} at n − 1 degrees of freedom: the smaller of Welch's, so wider.
        let t = a
            .ci95
            .filter(|_| a.sd > 0.0)
            .map_or(1.96, |h| h * n.sqrt() / a.sd);
        writeln!(
            md,
            "| {task} | {} | {} | {} | {} | {} | {:+.3} ± {:.3} |",
            per[0][0].2,
            cell(&sampled[0]),
            cell(&sampled[1]),
            cell(&greedy[0]),
            cell(&greedy[1]),
            b.mean - a.mean,
            t * se
        )
        .unwrap();
    }
    std::fs::create_dir_all(OUT).unwrap();
    std::fs::write(Path::new(OUT).join("README.md"), &md).unwrap();
    print!("{md}");
}
