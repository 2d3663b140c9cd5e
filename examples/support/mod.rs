//! Shared by the comparison examples: train one run, evaluate it, and write a task's table and learning-curve plot.
#![allow(dead_code)]

pub mod cache;

use std::fmt::Write as _;
use std::path::Path;

use gpo_report::plot::{mean_curves, CurveGroup};
use gpo_report::stats::{mean_sd_cell, Summary};
use gpo_train::algo::{Algo, Role};
use gpo_train::config::{Learner, TrainConfig};
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;

/// `[SEEDS [OUT_DIR [TASK…]]]` from the command line, with defaults.
pub fn seeds_out_tasks(seeds: u64, tasks: &[&str]) -> (u64, std::path::PathBuf, Vec<String>) {
    let args: Vec<String> = std::env::args().collect();
    let seeds = args.get(1).map_or(seeds, |s| s.parse().unwrap());
    let out = std::path::PathBuf::from(args.get(2).map_or("docs/results", String::as_str));
    let tasks = if args.len() > 3 {
        args[3..].to_vec()
    } else {
        tasks.iter().map(|t| (*t).to_owned()).collect()
    };
    (seeds, out, tasks)
}

/// One finished run.
pub struct Run {
    pub task: String,
    pub algo: Algo,
    pub seed: u64,
    /// Learner return, sampled actions.
    pub learner: f64,
    /// Learner return with the deployed (deterministic) action.
    pub deployed: f64,
    pub guider: Option<f64>,
    /// `(env steps, learner return)` at each in-training evaluation.
    pub curve: Vec<(f64, f64)>,
    pub steps: u64,
    pub steps_per_s: f64,
}

/// Trains `algo` on `task` with the task's defaults (and `steps` if given),
/// then evaluates learner and guider on `episodes` episodes.
pub fn train(task: &str, algo: Algo, seed: u64, steps: Option<u64>, episodes: usize) -> Run {
    let mut cfg = TrainConfig::defaults(task, algo);
    // The paper's learner, as these tables were measured, where a
    // partially observed physics task now defaults to a history window.
    if cfg.learner_kind() == Learner::History {
        cfg.set_learner(Learner::Mlp, None);
    }
    cfg.seed = seed;
    if let Some(s) = steps {
        cfg.total_steps = s;
    }
    let mut t = Trainer::new(cfg).unwrap();
    let mut curve = vec![];
    let mut rates = vec![];
    while !t.done() {
        let m = t.step();
        rates.push(m.steps_per_s);
        if m.iteration % t.cfg.eval_every == 0 {
            if let Some(l) = m.learner_return {
                curve.push((m.env_steps as f64, l));
            }
        }
    }
    let eval = |role, deterministic| {
        // The run's own task: its noise override and a history learner's window.
        evaluate(
            &t.agent,
            t.cfg.task_ref(),
            role,
            episodes,
            1_000 + seed,
            deterministic,
        )
    };
    Run {
        task: task.to_owned(),
        algo,
        seed,
        learner: eval(Role::Learner, false).unwrap().mean,
        deployed: eval(Role::Learner, true).unwrap().mean,
        guider: eval(Role::Guider, false).map(|r| r.mean),
        curve,
        steps: t.env_steps(),
        // Median over iterations: robust to the machine's other load.
        steps_per_s: {
            rates.sort_by(f64::total_cmp);
            rates[rates.len() / 2]
        },
    }
}

/// Mean and sample sd (n − 1) of the learner return of `algo` on `task` over its runs.
pub fn learner_stats(runs: &[Run], task: &str, algo: Algo) -> (f64, f64) {
    let v: Vec<f64> = cell(runs, task, algo).iter().map(|r| r.learner).collect();
    let s = Summary::of(&v);
    (s.mean, s.sd)
}

fn cell<'a>(runs: &'a [Run], task: &str, algo: Algo) -> Vec<&'a Run> {
    runs.iter()
        .filter(|r| r.task == task && r.algo == algo)
        .collect()
}

/// Appends `task`'s table to `md` and writes its plot `OUT/PREFIX-TASK.svg`.
#[allow(clippy::too_many_arguments)]
pub fn section(
    md: &mut String,
    out: &Path,
    prefix: &str,
    task: &str,
    algos: &[Algo],
    runs: &[Run],
    digits: usize,
    deployed: bool,
) {
    let first = cell(runs, task, algos[0]);
    let steps = first.first().map_or(0, |r| r.steps);
    let seeds = first.len();
    writeln!(md, "## `{task}` ({steps} env steps per run)\n").unwrap();
    let (dh, dl) = if deployed {
        (" learner, argmax |", "---|")
    } else {
        ("", "")
    };
    writeln!(
        md,
        "| algorithm | learner |{dh} guider | training steps/s |"
    )
    .unwrap();
    writeln!(md, "|---|---|{dl}---|---|").unwrap();
    for &algo in algos {
        let c = cell(runs, task, algo);
        let l: Vec<f64> = c.iter().map(|r| r.learner).collect();
        let d: Vec<f64> = c.iter().map(|r| r.deployed).collect();
        let g: Vec<f64> = c.iter().filter_map(|r| r.guider).collect();
        let tp = Summary::of(&c.iter().map(|r| r.steps_per_s).collect::<Vec<_>>()).mean;
        let dcell = if deployed {
            format!(" {} |", mean_sd_cell(&d, digits))
        } else {
            String::new()
        };
        writeln!(
            md,
            "| `{}` | {} |{dcell} {} | {tp:.0} |",
            algo.name(),
            mean_sd_cell(&l, digits),
            mean_sd_cell(&g, digits)
        )
        .unwrap();
    }
    writeln!(md, "\n![{task}]({prefix}-{task}.svg)\n").unwrap();
    let groups: Vec<CurveGroup> = algos
        .iter()
        .map(|&algo| {
            let curves = cell(runs, task, algo)
                .iter()
                .map(|r| r.curve.as_slice())
                .collect();
            (algo.name(), curves)
        })
        .collect();
    mean_curves(
        &out.join(format!("{prefix}-{task}.svg")),
        &format!("{task}: learner return (mean ± sd (n − 1), {seeds} seeds)"),
        &groups,
    )
    .unwrap();
}
