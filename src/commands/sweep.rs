//! `gpo sweep`: a grid of seeds × tasks × algorithms as independent `gpo train` jobs, for GNU parallel and for a Slurm array.
//!
//! ```toml
//! # sweep.toml: paths are relative to this file
//! out = "runs/sweep"              # one directory per run: OUT/TASK/ALGO/seed-S
//! tasks = ["cartpole-hard", "cartpole-easy"]
//! algos = ["ppo-asym", "gpo-clip"]
//! seeds = [0, 1, 2]               # or a count: seeds = 5 (0..5)
//! steps = 300000                  # optional: every run's --steps
//! config = "base.toml"            # optional: every run's --config
//!
//! [slurm]                         # optional: #SBATCH lines of slurm.sh
//! partition = "cpu"
//! time = "02:00:00"
//! cpus_per_task = 2
//! mem = "4G"
//! extra = ["--account=my-project"]
//! ```
//!
//! Each job is `gpo train … --continue`, so a job that is re-run after a
//! preemption resumes its run (SIGTERM checkpoints it) and a finished one is
//! left alone.
//!
//! Signals under Slurm: `slurm.sh` `exec`s gpo, so gpo *is* the job's batch
//! shell. `#SBATCH --signal=B:TERM@120` sends it SIGTERM 120 s before the
//! time limit (Slurm may send it up to a minute early); `scancel --full -s TERM
//! JOB` (or `--batch`) reaches it at any time, while `scancel -s TERM` without
//! them signals only job steps and so never reaches gpo. A plain `scancel`,
//! a preemption and the time limit itself send SIGTERM to every process,
//! then SIGKILL after the cluster's `KillWait` (30 s by default): long enough
//! for the checkpoint. `tests/integration/slurm_sweep.rs` runs each path on a one-node
//! cluster (`.ci/slurm-up`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};

use gpo_train::algo::Algo;
use gpo_train::env;

use super::export::absolute;
use super::train::parse_algo;

/// Arguments of `gpo sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The grid (TOML; `gpo sweep --help` shows its keys).
    #[arg(long, value_name = "FILE")]
    grid: PathBuf,
    /// The command that runs gpo on the machines that run the jobs [default: this executable].
    #[arg(long, value_name = "PATH")]
    gpo: Option<String>,
}

/// Seeds as a list or a count.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(untagged)]
enum Seeds {
    Count(u64),
    List(Vec<u64>),
}

/// `[slurm]`.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct Slurm {
    partition: Option<String>,
    time: Option<String>,
    cpus_per_task: Option<u32>,
    mem: Option<String>,
    #[serde(default)]
    extra: Vec<String>,
}

/// `sweep.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Grid {
    out: PathBuf,
    tasks: Vec<String>,
    algos: Vec<String>,
    seeds: Seeds,
    steps: Option<u64>,
    config: Option<PathBuf>,
    #[serde(default)]
    slurm: Slurm,
}

/// One run of the grid (`sweep.json` lists them, so `gpo report` can name
/// runs that never started).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// Task.
    pub task: String,
    /// Algorithm.
    pub algo: String,
    /// Seed.
    pub seed: u64,
    /// Its output directory.
    pub dir: PathBuf,
    /// The shell command that runs it.
    pub command: String,
}

/// `sweep.json`: the expanded grid.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepFile {
    /// The grid file it came from.
    pub grid: PathBuf,
    /// Every run, in job-list order.
    pub jobs: Vec<Job>,
}

/// The file name of the expanded grid in the sweep's `out`.
pub const SWEEP_FILE: &str = "sweep.json";

/// Single-quotes `s` for a POSIX shell.
fn quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:@+,".contains(c))
    {
        s.to_owned()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn err(path: &Path, field: &str, reason: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{}: {field}: {reason}", path.display())
}

/// Runs `gpo sweep`.
pub fn run(args: &SweepArgs) -> Result<ExitCode> {
    let path = &args.grid;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let grid: Grid = toml::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.message()))?;
    let base = absolute(path)?
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let out = base.join(&grid.out);
    if grid.tasks.is_empty() || grid.algos.is_empty() {
        return Err(err(path, "tasks/algos", "each needs at least one entry"));
    }
    for (i, t) in grid.tasks.iter().enumerate() {
        if env::make(t, 1, 0, None).is_none() {
            let hint = env::suggest(t)
                .map(|s| format!(" (did you mean {s:?}?)"))
                .unwrap_or_default();
            return Err(err(
                path,
                &format!("tasks[{i}]"),
                format!("unknown task {t:?}{hint}"),
            ));
        }
    }
    let algos: Vec<Algo> = grid
        .algos
        .iter()
        .enumerate()
        .map(|(i, a)| parse_algo(a).map_err(|e| err(path, &format!("algos[{i}]"), e)))
        .collect::<Result<_>>()?;
    let seeds: Vec<u64> = match &grid.seeds {
        Seeds::Count(n) => (0..*n).collect(),
        Seeds::List(l) => l.clone(),
    };
    if seeds.is_empty() {
        return Err(err(path, "seeds", "no seeds"));
    }
    let config = grid.config.as_ref().map(|c| base.join(c));
    if let Some(c) = &config {
        if !c.is_file() {
            return Err(err(
                path,
                "config",
                format!("{} does not exist", c.display()),
            ));
        }
    }
    let gpo = match &args.gpo {
        Some(g) => g.clone(),
        None => std::env::current_exe()
            .context("locating this executable (give --gpo)")?
            .display()
            .to_string(),
    };
    let mut jobs = vec![];
    for task in &grid.tasks {
        for algo in &algos {
            for seed in &seeds {
                let dir = out
                    .join(task)
                    .join(algo.name())
                    .join(format!("seed-{seed}"));
                let mut cmd = vec![
                    quote(&gpo),
                    "train".into(),
                    "--task".into(),
                    quote(task),
                    "--algo".into(),
                    algo.name().into(),
                    "--seed".into(),
                    seed.to_string(),
                ];
                if let Some(s) = grid.steps {
                    cmd.extend(["--steps".into(), s.to_string()]);
                }
                if let Some(c) = &config {
                    cmd.extend(["--config".into(), quote(&c.display().to_string())]);
                }
                cmd.extend([
                    "--out".into(),
                    quote(&dir.display().to_string()),
                    "--continue".into(),
                    "--quiet".into(),
                ]);
                jobs.push(Job {
                    task: task.clone(),
                    algo: algo.name().into(),
                    seed: *seed,
                    dir,
                    command: cmd.join(" "),
                });
            }
        }
    }
    std::fs::create_dir_all(out.join("logs"))
        .with_context(|| format!("creating {}", out.display()))?;
    let list: String = jobs.iter().map(|j| format!("{}\n", j.command)).collect();
    let jobs_path = out.join("jobs.txt");
    write(&jobs_path, &list)?;
    let s = &grid.slurm;
    let mut sbatch = vec![
        "--job-name=gpo-sweep".to_owned(),
        format!("--array=0-{}", jobs.len() - 1),
        format!("--output={}/logs/%A_%a.out", out.display()),
        format!("--cpus-per-task={}", s.cpus_per_task.unwrap_or(2)),
        // SIGTERM 120 s before the limit: gpo train checkpoints and exits;
        // a requeued or re-submitted job then continues it. `B:` sends it to
        // the batch shell, which is gpo itself (the script `exec`s it): without
        // `B:` Slurm signals only job steps (`srun`), and gpo would see
        // nothing until the limit's own SIGTERM, KillWait seconds before SIGKILL.
        "--signal=B:TERM@120".to_owned(),
    ];
    if let Some(p) = &s.partition {
        sbatch.push(format!("--partition={p}"));
    }
    if let Some(t) = &s.time {
        sbatch.push(format!("--time={t}"));
    }
    if let Some(m) = &s.mem {
        sbatch.push(format!("--mem={m}"));
    }
    sbatch.extend(s.extra.iter().cloned());
    let mut script = String::from("#!/bin/bash\n# Generated by `gpo sweep`: one run of jobs.txt per array index. Submit with `sbatch` on this file.\n");
    for line in &sbatch {
        script += &format!("#SBATCH {line}\n");
    }
    script += &format!(
        "set -euo pipefail\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-{}}}\"\n\
         line=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" {})\n\
         if [ -z \"$line\" ]; then echo \"no job $SLURM_ARRAY_TASK_ID in jobs.txt\" >&2; exit 2; fi\n\
         eval \"exec $line\"\n",
        s.cpus_per_task.unwrap_or(2),
        quote(&jobs_path.display().to_string())
    );
    let slurm_path = out.join("slurm.sh");
    write(&slurm_path, &script)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&slurm_path, std::fs::Permissions::from_mode(0o755));
    }
    let sweep = SweepFile {
        grid: absolute(path)?,
        jobs,
    };
    write(
        &out.join(SWEEP_FILE),
        &(serde_json::to_string_pretty(&sweep)? + "\n"),
    )?;
    say!(
        "{} runs ({} tasks × {} algorithms × {} seeds) in {}",
        sweep.jobs.len(),
        grid.tasks.len(),
        algos.len(),
        seeds.len(),
        out.display()
    );
    say!(
        "  GNU parallel:  parallel --jobs 2 --joblog {}/parallel.log < {}",
        out.display(),
        jobs_path.display()
    );
    say!("  Slurm array:   sbatch {}", slurm_path.display());
    say!("  one by one:    bash {}", jobs_path.display());
    say!("then:            gpo report {}", out.display());
    Ok(ExitCode::SUCCESS)
}

fn write(path: &Path, text: &str) -> Result<()> {
    gpo_export::output::write_file(path, text.as_bytes(), true)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_is_shell_safe() {
        assert_eq!(quote("runs/a-b_c.d"), "runs/a-b_c.d");
        assert_eq!(quote("my runs"), "'my runs'");
        assert_eq!(quote("it's"), r"'it'\''s'");
        assert_eq!(quote(""), "''");
    }
}
