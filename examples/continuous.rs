//! Regenerates `docs/results/continuous.md` and its plots: the paper's continuous-control comparison on rapier tasks.
//!
//! `cargo run --release --example continuous [-- SEEDS [OUT_DIR [TASK…]]]`
//! (defaults: 5 seeds, `docs/results`, `cartpole-hard inverted-double-pendulum-hard`).
//! Every run uses `TrainConfig::defaults` for its task (the paper's Brax
//! tables scaled to 2 cores; equal env steps for every algorithm); runs are
//! sequential so each gets both cores. The final learner and guider are
//! evaluated on 100 sampled episodes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::PathBuf;

use gpo_train::algo::{Algo, Role};
use gpo_train::config::TrainConfig;
use gpo_train::env::TaskRef;
use gpo_train::eval::evaluate;
use gpo_train::plot::{mean_curves, mean_std, mean_std_cell, CurveGroup};
use gpo_train::trainer::Trainer;

const ALGOS: [Algo; 5] = [
    Algo::Ppo,
    Algo::PpoAsym,
    Algo::GpoNaive,
    Algo::GpoPenalty,
    Algo::GpoClip,
];
const EVAL_EPISODES: usize = 100;

struct Run {
    task: String,
    algo: Algo,
    learner: f64,
    guider: Option<f64>,
    curve: Vec<(f64, f64)>,
    steps: u64,
    steps_per_s: f64,
}

fn train(task: &str, algo: Algo, seed: u64) -> Run {
    let mut cfg = TrainConfig::defaults(task, algo);
    cfg.seed = seed;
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
    let eval = |role| {
        evaluate(
            &t.agent,
            TaskRef::new(task),
            role,
            EVAL_EPISODES,
            1_000 + seed,
            false,
        )
    };
    Run {
        task: task.to_owned(),
        algo,
        learner: eval(Role::Learner).unwrap().mean,
        guider: eval(Role::Guider).map(|r| r.mean),
        curve,
        steps: t.env_steps(),
        // Median over iterations: robust to the machine's other load.
        steps_per_s: {
            rates.sort_by(f64::total_cmp);
            rates[rates.len() / 2]
        },
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).map_or(5, |s| s.parse().unwrap());
    let out = PathBuf::from(args.get(2).map_or("docs/results", String::as_str));
    let tasks: Vec<String> = if args.len() > 3 {
        args[3..].to_vec()
    } else {
        vec![
            "cartpole-hard".into(),
            "inverted-double-pendulum-hard".into(),
        ]
    };
    std::fs::create_dir_all(&out).unwrap();
    let mut runs = vec![];
    for task in &tasks {
        for algo in ALGOS {
            for seed in 0..seeds {
                let r = train(task, algo, seed);
                eprintln!(
                    "{task} {} seed {seed}: learner {:.1} guider {:?} ({:.0} steps/s)",
                    algo.name(),
                    r.learner,
                    r.guider.map(|g| (g * 10.0).round() / 10.0),
                    r.steps_per_s
                );
                runs.push(r);
            }
        }
    }
    let cell = |task: &str, algo: Algo| -> Vec<&Run> {
        runs.iter()
            .filter(|r| r.task == task && r.algo == algo)
            .collect()
    };
    let mut md = String::new();
    writeln!(
        md,
        "# Continuous control under partial observability (rapier2d)\n"
    )
    .unwrap();
    writeln!(
        md,
        "Learner (and guider) undiscounted return at the end of training, mean ± std over {seeds} seeds; \
         each value is the mean of {EVAL_EPISODES} sampled evaluation episodes. `-hard`: velocities removed \
         from the learner's view and Gaussian noise σ 0.3 on the rest; the guider sees the full noiseless state.\n"
    )
    .unwrap();
    writeln!(
        md,
        "Regenerate: `cargo run --release --example continuous` (hyperparameters: `TrainConfig::defaults`, \
         printed by the `config` section of each run's checkpoint).\n"
    )
    .unwrap();
    for task in &tasks {
        let steps = cell(task, Algo::Ppo).first().map_or(0, |r| r.steps);
        writeln!(md, "## `{task}` ({steps} env steps per run)\n").unwrap();
        writeln!(md, "| algorithm | learner | guider | training steps/s |").unwrap();
        writeln!(md, "|---|---|---|---|").unwrap();
        for algo in ALGOS {
            let c = cell(task, algo);
            let l: Vec<f64> = c.iter().map(|r| r.learner).collect();
            let g: Vec<f64> = c.iter().filter_map(|r| r.guider).collect();
            let (tp, _) = mean_std(&c.iter().map(|r| r.steps_per_s).collect::<Vec<_>>());
            writeln!(
                md,
                "| `{}` | {} | {} | {tp:.0} |",
                algo.name(),
                mean_std_cell(&l, 1),
                mean_std_cell(&g, 1)
            )
            .unwrap();
        }
        writeln!(md, "\n![{task}](continuous-{task}.svg)\n").unwrap();
        let groups: Vec<CurveGroup> = ALGOS
            .iter()
            .map(|&algo| {
                let runs = cell(task, algo)
                    .iter()
                    .map(|r| r.curve.as_slice())
                    .collect();
                (algo.name(), runs)
            })
            .collect();
        mean_curves(
            &out.join(format!("continuous-{task}.svg")),
            &format!("{task}: learner return (mean ± std, {seeds} seeds)"),
            &groups,
        )
        .unwrap();
    }
    std::fs::write(out.join("continuous.md"), &md).unwrap();
    print!("{md}");
}
