//! `gpo report`: merges finished runs (any `gpo train` output, e.g. a sweep's) into results tables and learning-curve plots, listing the runs that are not finished.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use serde::Deserialize;

use gpo_report::plot;
use gpo_report::stats;
use gpo_train::config::TrainConfig;

use super::sweep::{SweepFile, SWEEP_FILE};
use super::train::{Summary, SUMMARY};

/// Arguments of `gpo report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Directories to search (recursively) for runs; a sweep's `out` also
    /// names the runs that never started.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Where to write `report.md` and the plots [default: the first DIR].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// The parts of a checkpoint that say how far a run got.
#[derive(Debug, Deserialize)]
struct Progress {
    config: TrainConfig,
    state: ProgressState,
}

#[derive(Debug, Deserialize)]
struct ProgressState {
    iteration: u64,
}

/// A run directory and what is known about it.
#[derive(Debug)]
struct Run {
    dir: PathBuf,
    summary: Option<Summary>,
    /// `(task, algo, seed, iteration, iterations)` from the checkpoint.
    progress: Option<(String, String, u64, u64, u64)>,
    problem: Option<String>,
}

fn find_runs(dir: &Path, runs: &mut Vec<PathBuf>) {
    if dir.join("checkpoint.json").is_file() {
        runs.push(dir.to_path_buf());
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut subdirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    subdirs.sort();
    for d in subdirs {
        find_runs(&d, runs);
    }
}

fn read_run(dir: &Path) -> Run {
    let mut run = Run {
        dir: dir.to_path_buf(),
        summary: None,
        progress: None,
        problem: None,
    };
    let ckpt = dir.join("checkpoint.json");
    match std::fs::read(&ckpt)
        .map_err(|e| e.to_string())
        .and_then(|b| serde_json::from_slice::<Progress>(&b).map_err(|e| e.to_string()))
    {
        Ok(p) => {
            run.progress = Some((
                p.config.task.clone(),
                p.config.algo.name().into(),
                p.config.seed,
                p.state.iteration,
                p.config.iterations(),
            ))
        }
        Err(e) => run.problem = Some(format!("checkpoint.json unreadable: {e}")),
    }
    let path = dir.join(SUMMARY);
    if path.is_file() {
        match std::fs::read(&path)
            .map_err(|e| e.to_string())
            .and_then(|b| serde_json::from_slice::<Summary>(&b).map_err(|e| e.to_string()))
        {
            Ok(s) => run.summary = Some(s),
            Err(e) => run.problem = Some(format!("{SUMMARY} unreadable: {e}")),
        }
    }
    // Finished means: a summary, and the checkpoint at its last iteration.
    if let (Some(s), Some((.., it, n))) = (&run.summary, &run.progress) {
        if it < n {
            run.problem = Some(format!(
                "{SUMMARY} is from {} env steps but the checkpoint is at iteration {it} of {n}",
                s.env_steps
            ));
            run.summary = None;
        }
    }
    run
}

fn cell(v: &[f64]) -> (String, String) {
    if v.is_empty() {
        return ("—".into(), "—".into());
    }
    let s = stats::Summary::of(v);
    (
        format!("{:.3} ± {:.3}", s.mean, s.sd),
        s.interval().map_or("— (1 run)".into(), |[lo, hi]| {
            format!("[{lo:.3}, {hi:.3}]")
        }),
    )
}

/// `(env_steps, learner_return)` of a run's in-training evaluations.
fn curve(dir: &Path) -> Vec<(f64, f64)> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| Some((v["env_steps"].as_f64()?, v["learner_return"].as_f64()?)))
        .collect()
}

fn slug(task: &str) -> String {
    task.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

/// Runs `gpo report`.
pub fn run(args: &ReportArgs) -> Result<ExitCode> {
    let mut dirs = vec![];
    let mut planned = vec![];
    for d in &args.dirs {
        if !d.is_dir() {
            anyhow::bail!("{}: not a directory", d.display());
        }
        find_runs(d, &mut dirs);
        let sweep = d.join(SWEEP_FILE);
        if sweep.is_file() {
            let text = std::fs::read_to_string(&sweep)
                .with_context(|| format!("reading {}", sweep.display()))?;
            let s: SweepFile = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a gpo sweep file", sweep.display()))?;
            planned.extend(s.jobs);
        }
    }
    let runs: Vec<Run> = dirs.iter().map(|d| read_run(d)).collect();
    let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let seen: Vec<PathBuf> = runs.iter().map(|r| canon(&r.dir)).collect();
    let not_started: Vec<_> = planned
        .iter()
        .filter(|j| !seen.contains(&canon(&j.dir)))
        .collect();

    // (task, algo) → finished summaries and their directories.
    let mut groups: BTreeMap<(String, String), Vec<(&Summary, &Path)>> = BTreeMap::new();
    for r in &runs {
        if let Some(s) = &r.summary {
            groups
                .entry((s.task.clone(), s.algo.clone()))
                .or_default()
                .push((s, &r.dir));
        }
    }
    let finished: usize = groups.values().map(Vec::len).sum();
    let out = args.out.clone().unwrap_or_else(|| args.dirs[0].clone());
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;

    let mut md = String::from("# Results\n\n");
    let _ = writeln!(
        md,
        "Generated by `gpo report` from {finished} finished runs. Returns are each run's final evaluation \
         (`summary.json`: the mean over its evaluation episodes); the table gives the mean ± sample standard \
         deviation (n − 1) over runs and the 95 % confidence interval of that mean (Student t).\n"
    );
    let mut tasks: Vec<&String> = groups.keys().map(|(t, _)| t).collect();
    tasks.dedup();
    for task in tasks {
        let _ = writeln!(md, "## `{task}`\n");
        let _ = writeln!(
            md,
            "| algorithm | runs | env steps | learner (sampled) | 95 % CI | learner (deployed) | guider |\n|---|---:|---:|---|---|---|---|"
        );
        let mut curves = vec![];
        for ((t, algo), members) in groups.iter().filter(|((t, _), _)| t == task) {
            let _ = t;
            let pick = |f: fn(&Summary) -> Option<f64>| -> Vec<f64> {
                members.iter().filter_map(|(s, _)| f(s)).collect()
            };
            let (learner, ci) = cell(&pick(|s| Some(s.learner_return[0])));
            let (deployed, _) = cell(&pick(|s| Some(s.learner_return_deterministic[0])));
            let (guider, _) = cell(&pick(|s| s.guider_return.map(|g| g[0])));
            let steps: Vec<u64> = members.iter().map(|(s, _)| s.env_steps).collect();
            let steps = if steps.iter().all(|s| *s == steps[0]) {
                steps[0].to_string()
            } else {
                format!(
                    "{}–{}",
                    steps.iter().min().unwrap_or(&0),
                    steps.iter().max().unwrap_or(&0)
                )
            };
            let _ = writeln!(
                md,
                "| `{algo}` | {} | {steps} | {learner} | {ci} | {deployed} | {guider} |",
                members.len()
            );
            curves.push((
                algo.clone(),
                members.iter().map(|(_, d)| curve(d)).collect::<Vec<_>>(),
            ));
        }
        let file = format!("report-{}.svg", slug(task));
        let groups_ref: Vec<plot::CurveGroup<'_>> = curves
            .iter()
            .map(|(a, runs)| {
                (
                    a.as_str(),
                    runs.iter()
                        .map(Vec::as_slice)
                        .filter(|r| !r.is_empty())
                        .collect(),
                )
            })
            .collect();
        plot::mean_curves(
            &out.join(&file),
            &format!("{task}: learner return, mean ± std over runs"),
            &groups_ref,
        )?;
        let _ = writeln!(md, "\n![{task}]({file})\n");
    }

    let unfinished: Vec<&Run> = runs.iter().filter(|r| r.summary.is_none()).collect();
    if !unfinished.is_empty() || !not_started.is_empty() {
        let _ = writeln!(
            md,
            "## Not included\n\n| run | state | to finish it |\n|---|---|---|"
        );
        for r in &unfinished {
            let state = match (&r.problem, &r.progress) {
                (Some(p), _) => p.clone(),
                (None, Some((t, a, s, it, n))) => {
                    format!("{t} {a} seed {s}: iteration {it} of {n}")
                }
                (None, None) => "unknown".into(),
            };
            let _ = writeln!(
                md,
                "| `{}` | {state} | `gpo train --resume {}` |",
                r.dir.display(),
                r.dir.display()
            );
        }
        for j in &not_started {
            let _ = writeln!(
                md,
                "| `{}` | not started ({} {} seed {}) | `{}` |",
                j.dir.display(),
                j.task,
                j.algo,
                j.seed,
                j.command
            );
        }
    }
    let path = out.join("report.md");
    std::fs::write(&path, &md).with_context(|| format!("writing {}", path.display()))?;
    say!(
        "{finished} finished runs in {} groups; wrote {}",
        groups.len(),
        path.display()
    );
    for r in &unfinished {
        eprintln!(
            "skipped {}: {}",
            r.dir.display(),
            r.problem
                .clone()
                .unwrap_or_else(|| r.progress.as_ref().map_or(
                    "no progress".into(),
                    |(.., it, n)| format!(
                        "unfinished (iteration {it} of {n}); gpo train --resume {}",
                        r.dir.display()
                    )
                ))
        );
    }
    for j in &not_started {
        eprintln!("not started: {} ({})", j.dir.display(), j.command);
    }
    Ok(if finished == 0 {
        eprintln!("no finished runs to report");
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
