//! Regenerates `docs/results/memory.md` and its plots: PPO, PPO-asym, GPO-penalty and GPO-clip with GRU learners on the POPGym memory tasks.
//!
//! `cargo run --release --example memory [-- SEEDS [STEPS [OUT_DIR [TASK…]]]]`
//! (defaults: 3 seeds, 500 000 env steps per run as `TrainConfig::defaults`, `docs/results`, the
//! `-easy` level of all five tasks and `-hard` of `repeat-previous` and
//! `noisy-position-cartpole`). Every run uses `TrainConfig::defaults` for its
//! task (the paper's POPGym table scaled to 2 cores) with the same env
//! steps for every algorithm. Runs are independent and deterministic, so
//! they run two at a time (one per core); the final learner and guider are
//! evaluated on 100 episodes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use gpo_train::algo::Algo;
use rayon::prelude::*;

mod support;

const ALGOS: [Algo; 4] = [Algo::Ppo, Algo::PpoAsym, Algo::GpoPenalty, Algo::GpoClip];
const EVAL_EPISODES: usize = 100;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).map_or(3, |s| s.parse().unwrap());
    let steps: u64 = args.get(2).map_or(500_000, |s| s.parse().unwrap());
    let out = PathBuf::from(args.get(3).map_or("docs/results", String::as_str));
    let tasks: Vec<String> = if args.len() > 4 {
        args[4..].to_vec()
    } else {
        [
            "repeat-previous-easy",
            "repeat-previous-hard",
            "count-recall-easy",
            "autoencode-easy",
            "battleship-easy",
            "noisy-position-cartpole-easy",
            "noisy-position-cartpole-hard",
        ]
        .map(String::from)
        .to_vec()
    };
    std::fs::create_dir_all(&out).unwrap();
    let jobs: Vec<(String, Algo, u64)> = tasks
        .iter()
        .flat_map(|t| {
            ALGOS
                .iter()
                .flat_map(move |&a| (0..seeds).map(move |s| (t.clone(), a, s)))
        })
        .collect();
    let start = Instant::now();
    let runs: Vec<support::Run> = jobs
        .par_iter()
        .with_max_len(1)
        .map(|(task, algo, seed)| {
            let r = support::train(task, *algo, *seed, Some(steps), EVAL_EPISODES);
            eprintln!(
                "[{:6.0} s] {task} {} seed {seed}: learner {:.3} (argmax {:.3}) guider {:?}",
                start.elapsed().as_secs_f64(),
                algo.name(),
                r.learner,
                r.deployed,
                r.guider.map(|g| (g * 1000.0).round() / 1000.0),
            );
            r
        })
        .collect();
    let wall = start.elapsed().as_secs_f64();
    let mut md = String::new();
    writeln!(md, "# Memory tasks with GRU learners (POPGym semantics)\n").unwrap();
    writeln!(
        md,
        "Learner (and guider) episode return at the end of training, mean ± sd (n − 1) over {seeds} seeds; \
         each value is the mean of {EVAL_EPISODES} evaluation episodes with sampled actions \
         (`argmax`: the deployed, deterministic action the exported controller takes). Returns are \
         POPGym's, 1.0 at best. The learner is a GRU network (encoder 64 LeakyReLU → GRU 64 → 64 → \
         head, `MemoryNet::small`; the paper's 128→256 / GRU 256 / 128-128 is `MemoryNet::paper`); \
         the guider is feed-forward on `[s, o]`, where `s` is the task's privileged state (see each \
         task's module in `train/src/env/memory/`). GPO's parameters are the paper's POPGym column: \
         KL target 0.1, clip ρ 10, learner RL weight α 0 (0.001, 1.2 and 1 on the cart-pole). \
         {steps} env steps per run instead of the paper's 1.5·10⁷; all {} runs took {:.0} min on \
         this machine, two at a time.\n",
        jobs.len(),
        wall / 60.0
    )
    .unwrap();
    // The command as it was given, so a partial re-run names itself.
    let given = if args.len() > 1 {
        format!(" -- {}", args[1..].join(" "))
    } else {
        String::new()
    };
    writeln!(
        md,
        "Regenerate: `cargo run --release --example memory{given}` (hyperparameters: \
         `TrainConfig::defaults`; `gpo train --task T --algo A --seed S --steps {steps}` trains a run's networks).\n"
    )
    .unwrap();
    writeln!(md, "## Summary: does GPO-clip ≥ PPO-asym ≥ PPO hold?\n").unwrap();
    writeln!(
        md,
        "| task | ppo | ppo-asym | gpo-penalty | gpo-clip | gpo-clip ≥ ppo-asym | ppo-asym ≥ ppo |"
    )
    .unwrap();
    writeln!(md, "|---|---|---|---|---|---|---|").unwrap();
    // Within one standard error of the difference counts as a tie.
    let holds = |a: Algo, b: Algo, task: &str| -> &'static str {
        let (ma, sa) = support::learner_stats(&runs, task, a);
        let (mb, sb) = support::learner_stats(&runs, task, b);
        let se = ((sa * sa + sb * sb) / seeds as f64).sqrt();
        if ma >= mb {
            "yes"
        } else if mb - ma <= se {
            "tie (within 1 s.e.)"
        } else {
            "no"
        }
    };
    for task in &tasks {
        let m = |a| format!("{:.3}", support::learner_stats(&runs, task, a).0);
        writeln!(
            md,
            "| `{task}` | {} | {} | {} | {} | {} | {} |",
            m(Algo::Ppo),
            m(Algo::PpoAsym),
            m(Algo::GpoPenalty),
            m(Algo::GpoClip),
            holds(Algo::GpoClip, Algo::PpoAsym, task),
            holds(Algo::PpoAsym, Algo::Ppo, task),
        )
        .unwrap();
    }
    writeln!(md).unwrap();
    for task in &tasks {
        support::section(&mut md, &out, "memory", task, &ALGOS, &runs, 3, true);
    }
    std::fs::write(out.join("memory.md"), &md).unwrap();
    print!("{md}");
}
