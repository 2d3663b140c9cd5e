//! Regenerates `docs/results/didactic.md` and its plots: every algorithm on TigerDoor and TigerDoor-alt, 5 seeds each.
//!
//! `cargo run --release --example didactic [-- SEEDS [OUT_DIR]]` (defaults: 5, `docs/results`).
//! Each run uses the task defaults of `TrainConfig::defaults` (2·10⁵ env
//! steps); the final learner and guider are evaluated on 100 000 sampled
//! episodes (standard error ≤ 0.004 on TigerDoor-alt's 0/1/2 payoffs).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::Mutex;

use gpo_report::plot::{mean_curves, CurveGroup};
use gpo_report::stats::{mean_sd_cell, Summary};
use gpo_train::algo::{Algo, Role};
use gpo_train::config::TrainConfig;
use gpo_train::env::TaskRef;
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;

const TASKS: [&str; 2] = ["tigerdoor", "tigerdoor-alt"];
const EVAL_EPISODES: usize = 100_000;

#[derive(Clone)]
struct Run {
    task: &'static str,
    algo: Algo,
    learner: f64,
    guider: Option<f64>,
    curve: Vec<(f64, f64)>,
    steps: u64,
    steps_per_s: f64,
}

fn train(task: &'static str, algo: Algo, seed: u64) -> Run {
    let mut cfg = TrainConfig::defaults(task, algo);
    cfg.seed = seed;
    let mut t = Trainer::new(cfg).unwrap();
    let mut curve = vec![];
    let start = std::time::Instant::now();
    while !t.done() {
        let m = t.step();
        if let (true, Some(l)) = (m.iteration % t.cfg.eval_every == 0, m.learner_return) {
            curve.push((m.env_steps as f64, l));
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let learner = evaluate(
        &t.agent,
        TaskRef::new(task),
        Role::Learner,
        EVAL_EPISODES,
        1_000 + seed,
        false,
    )
    .unwrap()
    .mean;
    let guider = evaluate(
        &t.agent,
        TaskRef::new(task),
        Role::Guider,
        EVAL_EPISODES,
        1_000 + seed,
        false,
    )
    .map(|r| r.mean);
    Run {
        task,
        algo,
        learner,
        guider,
        curve,
        steps: t.env_steps(),
        steps_per_s: t.env_steps() as f64 / secs,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).map_or(5, |s| s.parse().unwrap());
    let out = PathBuf::from(args.get(2).map_or("docs/results", String::as_str));
    std::fs::create_dir_all(&out).unwrap();
    let jobs: Vec<(&'static str, Algo, u64)> = TASKS
        .iter()
        .flat_map(|t| {
            Algo::CO_TRAINING
                .iter()
                .flat_map(move |a| (0..seeds).map(move |s| (*t, *a, s)))
        })
        .collect();
    let queue = Mutex::new(jobs.into_iter());
    let runs = Mutex::new(vec![]);
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let Some((task, algo, seed)) = queue.lock().unwrap().next() else {
                    break;
                };
                let r = train(task, algo, seed);
                eprintln!(
                    "{task} {} seed {seed}: learner {:.4} guider {:?}",
                    algo.name(),
                    r.learner,
                    r.guider
                );
                runs.lock().unwrap().push(r);
            });
        }
    });
    let runs = runs.into_inner().unwrap();
    let cell = |task: &str, algo: Algo| -> Vec<Run> {
        runs.iter()
            .filter(|r| r.task == task && r.algo == algo)
            .cloned()
            .collect()
    };
    let mut md = String::new();
    let steps = runs.first().map_or(0, |r| r.steps);
    writeln!(md, "# Didactic result: TigerDoor and TigerDoor-alt\n").unwrap();
    writeln!(
        md,
        "Learner (and guider) undiscounted return after {steps} environment steps, mean ± sd (n − 1) over {seeds} seeds; \
         each value is the mean over {EVAL_EPISODES} sampled evaluation episodes. Optimal learner: 0.9 (TigerDoor), \
         1.0 (TigerDoor-alt); a learner that clones the privileged guider: 0.5 and 0.75.\n"
    )
    .unwrap();
    writeln!(md, "Regenerate: `cargo run --release --example didactic` (hyperparameters: `TrainConfig::defaults`).\n").unwrap();
    writeln!(md, "| algorithm | TigerDoor learner | TigerDoor guider | TigerDoor-alt learner | TigerDoor-alt guider |").unwrap();
    writeln!(md, "|---|---|---|---|---|").unwrap();
    for algo in Algo::CO_TRAINING {
        let mut row = format!("| `{}` |", algo.name());
        for task in TASKS {
            let c = cell(task, algo);
            let l: Vec<f64> = c.iter().map(|r| r.learner).collect();
            let g: Vec<f64> = c.iter().filter_map(|r| r.guider).collect();
            write!(row, " {} | {} |", mean_sd_cell(&l, 3), mean_sd_cell(&g, 3)).unwrap();
        }
        writeln!(md, "{row}").unwrap();
    }
    let tput = |task: &str, algo: Algo| {
        Summary::of(
            &cell(task, algo)
                .iter()
                .map(|r| r.steps_per_s)
                .collect::<Vec<_>>(),
        )
        .mean
    };
    writeln!(
        md,
        "\nThroughput on TigerDoor (training env steps/s, learning included, 2 runs in parallel on 2 cores): \
         `gpo-clip` {:.0}, `ppo-asym` {:.0}, ratio {:.2}.",
        tput("tigerdoor", Algo::GpoClip),
        tput("tigerdoor", Algo::PpoAsym),
        tput("tigerdoor", Algo::GpoClip) / tput("tigerdoor", Algo::PpoAsym)
    )
    .unwrap();
    std::fs::write(out.join("didactic.md"), &md).unwrap();
    for task in TASKS {
        let algos = [
            Algo::PpoBc,
            Algo::PpoAsym,
            Algo::GpoNaive,
            Algo::GpoPenalty,
            Algo::GpoClip,
        ];
        let cells: Vec<Vec<Run>> = algos.iter().map(|&a| cell(task, a)).collect();
        let groups: Vec<CurveGroup> = algos
            .iter()
            .zip(&cells)
            .map(|(algo, c)| (algo.name(), c.iter().map(|r| r.curve.as_slice()).collect()))
            .collect();
        mean_curves(
            &out.join(format!("didactic-{task}.svg")),
            &format!("{task}: learner return (mean ± sd (n − 1), {seeds} seeds)"),
            &groups,
        )
        .unwrap();
    }
    print!("{md}");
}
