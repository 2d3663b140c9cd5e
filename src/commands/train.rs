//! `gpo train`, `gpo eval`, `gpo tasks`, `gpo algos`.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use gpo_train::algo::{Algo, Role};
use gpo_train::checkpoint::Checkpoint;
use gpo_train::config::TrainConfig;
use gpo_train::env;
use gpo_train::eval::evaluate;
use gpo_train::plot::{self, Series};
use gpo_train::trainer::Trainer;

/// Arguments of `gpo train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Task (`gpo tasks`).
    #[arg(long, default_value = "tigerdoor-alt")]
    task: String,
    /// Algorithm (`gpo algos`). The default is the GPO variant that reached the
    /// optimum on every seed of docs/results/didactic.md.
    #[arg(long, default_value = "gpo-penalty")]
    algo: String,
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
    /// TOML file whose keys override the task's defaults (unknown keys are errors).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output directory: checkpoint.json, metrics.jsonl, curves.svg.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Continue the run in DIR from its checkpoint (bit-exactly; --steps may raise the total).
    #[arg(long)]
    resume: bool,
    /// Start a new run even if DIR holds one (its checkpoint and metrics are replaced).
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Write the checkpoint every N iterations (and always at the end).
    #[arg(long, default_value_t = 10, value_name = "N")]
    checkpoint_every: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn parse_algo(name: &str) -> Result<Algo> {
    Algo::parse(name).with_context(|| {
        format!(
            "unknown algorithm {name:?}; one of: {}",
            Algo::ALL.map(|a| a.name()).join(", ")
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

/// Runs `gpo train`.
pub fn run(args: &TrainArgs) -> Result<ExitCode> {
    let ckpt_path = args.out.join("checkpoint.json");
    let mut trainer = if args.resume {
        let ckpt = Checkpoint::load(&ckpt_path)?;
        let mut t = Trainer::resume(ckpt, &ckpt_path.display().to_string())?;
        if let Some(steps) = args.steps {
            t.cfg.total_steps = steps;
        }
        t
    } else {
        if ckpt_path.exists() && !args.force {
            bail!("{}: a run already exists here; pass --resume to continue it or choose another --out (or --force to start over)", ckpt_path.display());
        }
        let algo = parse_algo(&args.algo)?;
        // An unknown task is Trainer::new's typed error (with a suggestion).
        let mut cfg = TrainConfig::defaults(&args.task, algo);
        if let Some(path) = &args.config {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            cfg = TrainConfig::with_toml(&cfg, &text, &path.display().to_string())?;
            cfg.task = args.task.clone();
            cfg.algo = algo;
        }
        if let Some(seed) = args.seed {
            cfg.seed = seed;
        }
        if let Some(steps) = args.steps {
            cfg.total_steps = steps;
        }
        if args.noise.is_some() {
            cfg.noise = args.noise;
        }
        cfg.validate()
            .map_err(|m| anyhow::anyhow!("invalid configuration: {m}"))?;
        Trainer::new(cfg)?
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let metrics_path = args.out.join("metrics.jsonl");
    if !args.resume {
        // A fresh run starts a fresh log.
        std::fs::write(&metrics_path, b"")
            .with_context(|| format!("writing {}", metrics_path.display()))?;
    }
    let mut log = OpenOptions::new()
        .append(true)
        .create(true)
        .open(&metrics_path)
        .with_context(|| format!("opening {}", metrics_path.display()))?;
    let mut history: Vec<Point> = std::fs::read_to_string(&metrics_path)
        .unwrap_or_default()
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
    let total = trainer.cfg.iterations();
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} it  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(trainer.iteration);
    let title = format!(
        "{} on {} (seed {})",
        trainer.cfg.algo.name(),
        trainer.cfg.task,
        trainer.cfg.seed
    );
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
        if trainer.iteration % args.checkpoint_every.max(1) == 0 || trainer.done() {
            trainer.checkpoint().save(&ckpt_path)?;
        }
    }
    bar.finish_and_clear();
    write_curves(&args.out, &history, &title)?;
    // The in-training evaluations are small; the summary gets its own.
    // (Simulated episodes are up to 1000 steps long: fewer, longer ones.)
    let episodes = if env::accepts_noise(&trainer.cfg.task) {
        trainer.cfg.eval_episodes.max(100)
    } else {
        trainer.cfg.eval_episodes.max(2000)
    };
    let seed = trainer.cfg.seed ^ 0x5eed;
    let show = |role| {
        evaluate(
            &trainer.agent,
            trainer.cfg.task_ref(),
            role,
            episodes,
            seed,
            false,
        )
        .map_or("n/a".to_owned(), |r| {
            format!("{:.3} ± {:.3}", r.mean, r.std)
        })
    };
    say!(
        "trained {} on {} for {} env steps: learner return {}, guider return {} ({episodes} sampled episodes)",
        trainer.cfg.algo.name(),
        trainer.cfg.task,
        trainer.env_steps(),
        show(Role::Learner),
        show(Role::Guider),
    );
    say!(
        "wrote {}, {}, {}",
        ckpt_path.display(),
        metrics_path.display(),
        args.out.join("curves.svg").display()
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
