//! `gpo train`, `gpo eval`, `gpo tasks`, `gpo algos`.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use gpo_report::plot::{self, Series};
use gpo_train::algo::{Algo, Role};
use gpo_train::checkpoint::Checkpoint;
use gpo_train::config::{Learner, TrainConfig, DEFAULT_ALGO, DEFAULT_TASK};
use gpo_train::env;
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;
use serde::{Deserialize, Serialize};

use super::interrupt;

/// Arguments of `gpo train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Task (`gpo tasks`) [default: the config's `task`, else tigerdoor-alt].
    #[arg(long)]
    task: Option<String>,
    /// Algorithm (`gpo algos`) [default: the config's `algo`, else gpo-penalty, the GPO
    /// variant that reached the optimum on every seed of docs/results/didactic.md].
    #[arg(long)]
    algo: Option<String>,
    /// Seed of every random stream.
    #[arg(long)]
    seed: Option<u64>,
    /// Environment steps (rounded up to whole iterations).
    #[arg(long)]
    steps: Option<u64>,
    /// Observation noise σ on the learner's view, replacing the variant's
    /// (simulated tasks; e.g. `--task cartpole-stateless --noise 0.5`).
    #[arg(long, value_name = "SIGMA")]
    noise: Option<f64>,
    /// The learner's network, replacing the config's `learner`: mlp (the
    /// current observation), gru (recurrent, sized by `memory`), or history
    /// (a feed-forward network on the last `--history` observations).
    #[arg(long, value_enum, conflicts_with = "resume")]
    learner: Option<LearnerArg>,
    /// Window of a history learner [default: the config's `history`, else 4].
    #[arg(long, value_name = "K", conflicts_with = "resume")]
    history: Option<usize>,
    /// TOML file of hyperparameters (`gpo config --print-default` writes one; unknown keys are errors).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The pre-trained privileged teacher of a teacher-first algorithm (dagger, ppo-bc-t,
    /// advisor, elf, elf-asym, l2t-ppo): the checkpoint of a `ppo` run on the
    /// full-observation task (e.g. `cartpole` for `cartpole-hard`), or of a run on
    /// this task with a separate guider. Overrides the config's `teacher`.
    #[arg(long, value_name = "CHECKPOINT")]
    teacher: Option<PathBuf>,
    /// Output directory: checkpoint.json, metrics.jsonl, curves.svg, summary.json.
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Continue the run in DIR from its checkpoint, bit-exactly (--steps may raise the total).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "task", "algo", "seed", "noise", "config", "teacher", "force"])]
    resume: Option<PathBuf>,
    /// Start a new run even if DIR holds one (its checkpoint and metrics are replaced).
    #[arg(long, conflicts_with = "continue_run")]
    force: bool,
    /// For job scripts: if DIR holds this same run, finish it (resume) or, if
    /// finished, do nothing; otherwise start it. A run with another
    /// configuration in DIR is an error.
    #[arg(long = "continue", id = "continue_run")]
    continue_run: bool,
    /// Write the checkpoint every N iterations (and always at the end, and on Ctrl-C).
    #[arg(long, default_value_t = 10, value_name = "N")]
    checkpoint_every: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

pub(crate) fn parse_algo(name: &str) -> Result<Algo> {
    Algo::parse(name).with_context(|| {
        let known = Algo::ALL.map(|a| a.name());
        let hint = env::closest(name, known)
            .map(|s| format!("did you mean {s:?}? "))
            .unwrap_or_default();
        format!(
            "unknown algorithm {name:?}; {hint}one of: {}",
            known.join(", ")
        )
    })
}

/// `(env_steps, learner_return, guider_return)` of one iteration.
type Point = (f64, Option<f64>, Option<f64>);

fn write_curves(out: &Path, metrics: &[Point], title: &str) -> Result<()> {
    let pick = |f: fn(&Point) -> Option<f64>| -> Vec<(f64, f64)> {
        metrics
            .iter()
            .filter_map(|m| f(m).map(|v| (m.0, v)))
            .collect()
    };
    let mut series = vec![Series {
        label: "learner".into(),
        points: pick(|m| m.1),
        band: None,
    }];
    let guider = pick(|m| m.2);
    if !guider.is_empty() {
        series.push(Series {
            label: "guider".into(),
            points: guider,
            band: None,
        });
    }
    plot::curves(&out.join("curves.svg"), title, &series)?;
    Ok(())
}

/// `--learner`: what the learner network is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum LearnerArg {
    /// Feed-forward on the current observation.
    Mlp,
    /// Recurrent (encoder → GRU → head).
    Gru,
    /// Feed-forward on a window of the last observations.
    History,
}

impl From<LearnerArg> for Learner {
    fn from(a: LearnerArg) -> Self {
        match a {
            LearnerArg::Mlp => Learner::Mlp,
            LearnerArg::Gru => Learner::Gru,
            LearnerArg::History => Learner::History,
        }
    }
}

/// A new run's configuration from the command line (task, algorithm, config
/// file, overrides); `fallback` is the `(task, algo)` when neither the
/// command line nor the file names them.
pub(crate) struct NewRun<'a> {
    pub task: Option<&'a str>,
    pub algo: Option<&'a str>,
    pub config: Option<&'a Path>,
    pub seed: Option<u64>,
    pub steps: Option<u64>,
    pub noise: Option<f64>,
    pub learner: Option<LearnerArg>,
    pub history: Option<usize>,
    pub teacher: Option<&'a Path>,
    pub fallback: (&'a str, Algo),
    /// A configuration document used when `config` is `None`: `(text, name)`.
    pub builtin: Option<(&'a str, &'a str)>,
}

impl NewRun<'_> {
    /// The resolved, validated configuration.
    pub(crate) fn config(&self) -> Result<TrainConfig> {
        let algo = self.algo.map(parse_algo).transpose()?;
        let text = self
            .config
            .map(|p| std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display())))
            .transpose()?;
        let path = self.config.map(|p| p.display().to_string());
        let file = text.as_deref().zip(path.as_deref()).or(self.builtin);
        let mut cfg = TrainConfig::resolve_or(file, self.task, algo, self.fallback)?;
        if let Some(seed) = self.seed {
            cfg.seed = seed;
        }
        if let Some(steps) = self.steps {
            cfg.total_steps = steps;
        }
        if self.noise.is_some() {
            cfg.noise = self.noise;
        }
        match (self.learner, self.history) {
            (Some(l), k) => cfg.set_learner(l.into(), k),
            (None, Some(k)) if cfg.learner_kind() == Learner::History => cfg.history = Some(k),
            (None, Some(k)) => bail!(
                "--history {k}: the learner is {:?}; a window needs --learner history",
                cfg.learner_kind().name()
            ),
            (None, None) => {}
        }
        if let Some(t) = self.teacher {
            cfg.teacher = Some(t.to_path_buf());
            cfg.validate()
                .map_err(|message| anyhow::anyhow!("--teacher {}: {message}", t.display()))?;
        }
        cfg.validate()
            .map_err(|m| anyhow::anyhow!("invalid configuration: {m}"))?;
        Ok(cfg)
    }

    /// A trainer for it; an unknown task is `Trainer::new`'s typed error (with a suggestion).
    pub(crate) fn trainer(&self) -> Result<Trainer> {
        Ok(Trainer::new(self.config()?)?)
    }
}

/// A run's trainer resumed from `dir/checkpoint.json`.
pub(crate) fn resume_trainer(dir: &Path, steps: Option<u64>) -> Result<Trainer> {
    let ckpt_path = dir.join("checkpoint.json");
    if !ckpt_path.exists() {
        bail!(
            "{}: no checkpoint to resume; a run starts with `gpo train --out {}`",
            ckpt_path.display(),
            dir.display()
        );
    }
    let ckpt = Checkpoint::load(&ckpt_path)?;
    let mut t = Trainer::resume(ckpt, &ckpt_path.display().to_string())?;
    if let Some(steps) = steps {
        t.cfg.total_steps = steps;
        // DAgger's dataset grows with total_steps: the budget again.
        t.cfg
            .validate()
            .with_context(|| format!("--steps {steps}"))?;
    }
    Ok(t)
}

/// How a training loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ended {
    /// `total_steps` reached.
    Done,
    /// Ctrl-C or SIGTERM: the checkpoint is at the last whole iteration.
    Interrupted,
}

/// Trains until done or interrupted, writing `dir/metrics.jsonl` (appended
/// on resume, started afresh otherwise), checkpoints and `curves.svg`, with
/// a progress bar (iterations, rate, ETA, latest returns) unless `quiet`.
/// On an interrupt it says that `resume` (a command line) continues the work.
pub(crate) fn train_loop(
    trainer: &mut Trainer,
    dir: &Path,
    fresh: bool,
    checkpoint_every: u64,
    quiet: bool,
    resume: &str,
) -> Result<Ended> {
    let ckpt_path = dir.join("checkpoint.json");
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let metrics_path = dir.join("metrics.jsonl");
    // A fresh run starts a fresh log; a resumed one drops what was logged
    // after its checkpoint (a killed process), since it re-does those iterations.
    let kept: String = if fresh {
        String::new()
    } else {
        std::fs::read_to_string(&metrics_path)
            .unwrap_or_default()
            .lines()
            .filter(|l| {
                serde_json::from_str::<serde_json::Value>(l)
                    .ok()
                    .and_then(|v| v["iteration"].as_u64())
                    .is_some_and(|i| i <= trainer.iteration)
            })
            .flat_map(|l| [l, "\n"])
            .collect()
    };
    gpo_export::output::write_file(&metrics_path, kept.as_bytes(), true)
        .with_context(|| format!("writing {}", metrics_path.display()))?;
    // A summary of an earlier (or shorter) run no longer describes this one.
    let _ = std::fs::remove_file(dir.join(SUMMARY));
    let mut log = OpenOptions::new()
        .append(true)
        .create(true)
        .open(&metrics_path)
        .with_context(|| format!("opening {}", metrics_path.display()))?;
    let mut history: Vec<Point> = kept
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .map(|v| {
            (
                v["env_steps"].as_f64().unwrap_or(0.0),
                v["learner_return"].as_f64(),
                v["guider_return"].as_f64(),
            )
        })
        .collect();
    let _graceful = interrupt::install();
    let total = trainer.cfg.iterations();
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} it, {per_sec}, ETA {eta}  {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(trainer.iteration);
    bar.reset_eta();
    let title = format!(
        "{} on {} (seed {})",
        trainer.cfg.algo.name(),
        trainer.cfg.task,
        trainer.cfg.seed
    );
    let mut ended = Ended::Done;
    while !trainer.done() {
        let m = trainer.step();
        writeln!(log, "{}", m.to_json())
            .with_context(|| format!("writing {}", metrics_path.display()))?;
        history.push((m.env_steps as f64, m.learner_return, m.guider_return));
        let fmt = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.3}"));
        bar.set_message(format!(
            "{:.0} steps/s  learner {}  guider {}  kl {:.4}  α {:.3}",
            m.steps_per_s,
            fmt(m.learner_return),
            fmt(m.guider_return),
            m.stats.kl,
            m.alpha
        ));
        bar.set_position(trainer.iteration);
        let stop = interrupt::requested();
        if stop || trainer.iteration % checkpoint_every.max(1) == 0 || trainer.done() {
            trainer.checkpoint().save(&ckpt_path)?;
        }
        if stop && !trainer.done() {
            ended = Ended::Interrupted;
            break;
        }
    }
    bar.finish_and_clear();
    write_curves(dir, &history, &title)?;
    if ended == Ended::Interrupted {
        eprintln!(
            "interrupted after iteration {} of {} ({} env steps); checkpoint written to {}\n\
             resume bit-exactly with: {resume}",
            trainer.iteration,
            total,
            trainer.env_steps(),
            ckpt_path.display(),
        );
    }
    Ok(ended)
}

/// `summary.json`: written when a run has reached its `total_steps`; `gpo
/// report` counts a run as finished only if it has one.
pub const SUMMARY: &str = "summary.json";

/// The final evaluation of a finished run (`DIR/summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Task.
    pub task: String,
    /// Algorithm.
    pub algo: String,
    /// Seed.
    pub seed: u64,
    /// Environment steps trained.
    pub env_steps: u64,
    /// Episodes per evaluation below.
    pub episodes: usize,
    /// Learner return with sampled actions: mean, std over episodes.
    pub learner_return: [f64; 2],
    /// Learner return with the deployed (argmax or mean) action.
    pub learner_return_deterministic: [f64; 2],
    /// Guider return with sampled actions (`None` for algorithms without a
    /// guider; the teacher's for the teacher-first algorithms).
    pub guider_return: Option<[f64; 2]>,
    /// Environment steps the teacher of a teacher-first run was trained for
    /// (its cost, on top of `env_steps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teacher_env_steps: Option<u64>,
}

/// Evaluates a finished run and writes `dir/summary.json`.
pub(crate) fn summarize(trainer: &Trainer, dir: &Path) -> Result<Summary> {
    // The in-training evaluations are small; the summary gets its own.
    // (Simulated episodes are up to 1000 steps long: fewer, longer ones.)
    let episodes = if env::accepts_noise(&trainer.cfg.task) {
        trainer.cfg.eval_episodes.max(100)
    } else {
        trainer.cfg.eval_episodes.max(2000)
    };
    let seed = trainer.cfg.seed ^ 0x5eed;
    let eval = |role, deterministic| {
        evaluate(
            &trainer.agent,
            trainer.cfg.task_ref(),
            role,
            episodes,
            seed,
            deterministic,
        )
        .map(|r| [r.mean, r.std])
    };
    let learner = eval(Role::Learner, false).context("the run has no learner to evaluate")?;
    let summary = Summary {
        task: trainer.cfg.task.clone(),
        algo: trainer.cfg.algo.name().into(),
        seed: trainer.cfg.seed,
        env_steps: trainer.env_steps(),
        episodes,
        learner_return: learner,
        learner_return_deterministic: eval(Role::Learner, true).unwrap_or(learner),
        guider_return: eval(Role::Guider, false),
        teacher_env_steps: trainer.agent.teacher.as_ref().map(|t| t.env_steps),
    };
    let path = dir.join(SUMMARY);
    let text = serde_json::to_string_pretty(&summary)?;
    gpo_export::output::write_file(&path, text.as_bytes(), true)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(summary)
}

/// `"m ± s"` with three decimals.
pub(crate) fn pm(v: [f64; 2]) -> String {
    format!("{:.3} ± {:.3}", v[0], v[1])
}

/// The first keys in which two configurations differ, as `key: a ≠ b`.
fn config_difference(a: &TrainConfig, b: &TrainConfig) -> String {
    let (Ok(ta), Ok(tb)) = (toml::Table::try_from(a), toml::Table::try_from(b)) else {
        return "unreadable".into();
    };
    let keys: std::collections::BTreeSet<&String> = ta.keys().chain(tb.keys()).collect();
    let diffs: Vec<String> = keys
        .into_iter()
        .filter(|k| ta.get(*k) != tb.get(*k))
        .take(3)
        .map(|k| {
            let show = |t: &toml::Table| t.get(k).map_or("unset".into(), |v| v.to_string());
            format!("{k}: {} ≠ {}", show(&ta), show(&tb))
        })
        .collect();
    diffs.join(", ")
}

/// Runs `gpo train`.
pub fn run(args: &TrainArgs) -> Result<ExitCode> {
    let new_run = NewRun {
        task: args.task.as_deref(),
        algo: args.algo.as_deref(),
        config: args.config.as_deref(),
        seed: args.seed,
        steps: args.steps,
        noise: args.noise,
        learner: args.learner,
        history: args.history,
        teacher: args.teacher.as_deref(),
        fallback: (DEFAULT_TASK, DEFAULT_ALGO),
        builtin: None,
    };
    let (mut trainer, dir, fresh) = match (&args.resume, &args.out) {
        (Some(dir), _) => (resume_trainer(dir, args.steps)?, dir.clone(), false),
        (None, Some(dir)) if args.continue_run && dir.join("checkpoint.json").exists() => {
            let wanted = new_run.config()?;
            let t = resume_trainer(dir, None)?;
            if t.cfg != wanted {
                bail!(
                    "{}: holds a run with another configuration ({}); choose another --out, or --force to replace it",
                    dir.join("checkpoint.json").display(),
                    config_difference(&t.cfg, &wanted)
                );
            }
            if t.done() && dir.join(SUMMARY).exists() {
                say!(
                    "{}: already finished ({} env steps)",
                    dir.display(),
                    t.env_steps()
                );
                return Ok(ExitCode::SUCCESS);
            }
            eprintln!(
                "continuing {} from iteration {}",
                dir.display(),
                t.iteration
            );
            (t, dir.clone(), false)
        }
        (None, Some(dir)) => {
            let ckpt_path = dir.join("checkpoint.json");
            if ckpt_path.exists() && !args.force {
                bail!("{}: a run already exists here; continue it with `gpo train --resume {}`, choose another --out, or pass --force to start over", ckpt_path.display(), dir.display());
            }
            (new_run.trainer()?, dir.clone(), true)
        }
        (None, None) => bail!("give --out DIR for a new run or --resume DIR to continue one"),
    };
    let resume = format!("gpo train --resume {}", dir.display());
    if train_loop(
        &mut trainer,
        &dir,
        fresh,
        args.checkpoint_every,
        args.quiet,
        &resume,
    )? == Ended::Interrupted
    {
        return Ok(ExitCode::from(130));
    }
    let s = summarize(&trainer, &dir)?;
    say!(
        "trained {} on {} for {} env steps: learner return {}, guider return {} ({} sampled episodes)",
        s.algo,
        s.task,
        s.env_steps,
        pm(s.learner_return),
        s.guider_return.map_or("n/a".into(), pm),
        s.episodes
    );
    say!(
        "wrote {}, {}, {}, {}",
        dir.join("checkpoint.json").display(),
        dir.join("metrics.jsonl").display(),
        dir.join("curves.svg").display(),
        dir.join(SUMMARY).display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `gpo eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Checkpoint written by `gpo train`.
    #[arg(long, value_name = "FILE")]
    checkpoint: PathBuf,
    /// Episodes to average.
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Seed of the evaluation episodes.
    #[arg(long, default_value_t = 12345)]
    seed: u64,
    /// Use the deployed action (argmax or mean) instead of sampling.
    #[arg(long)]
    deterministic: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `gpo eval`.
pub fn eval(args: &EvalArgs) -> Result<ExitCode> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let ckpt = Checkpoint::load(&args.checkpoint)?;
    let agent = &ckpt.state.agent;
    let task = &ckpt.config.task;
    let learner = evaluate(
        agent,
        ckpt.config.task_ref(),
        Role::Learner,
        args.episodes,
        args.seed,
        args.deterministic,
    )
    .with_context(|| {
        format!(
            "{}: task {task:?} is not known to this build",
            args.checkpoint.display()
        )
    })?;
    let guider = evaluate(
        agent,
        ckpt.config.task_ref(),
        Role::Guider,
        args.episodes,
        args.seed,
        args.deterministic,
    );
    if args.json {
        let v = serde_json::json!({
            "learner_return_mean": learner.mean,
            "learner_return_std": learner.std,
            "guider_return_mean": guider.map(|g| g.mean),
            "guider_return_std": guider.map(|g| g.std),
            "episodes": args.episodes,
            "deterministic": args.deterministic,
        });
        say!("{v}");
    } else {
        say!(
            "learner: {:.4} ± {:.4} over {} episodes",
            learner.mean,
            learner.std,
            args.episodes
        );
        if let Some(g) = guider {
            say!("guider:  {:.4} ± {:.4}", g.mean, g.std);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `gpo tasks`.
pub fn tasks() -> Result<ExitCode> {
    for (name, desc) in env::tasks() {
        say!("{name:<34} {desc}");
    }
    Ok(ExitCode::SUCCESS)
}

/// `gpo algos`.
pub fn algos() -> Result<ExitCode> {
    for a in Algo::ALL {
        say!("{:<14} {}", a.name(), a.description());
    }
    Ok(ExitCode::SUCCESS)
}
