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

use gpo_train::algo::Algo;

mod support;

const ALGOS: [Algo; 5] = [
    Algo::Ppo,
    Algo::PpoAsym,
    Algo::GpoNaive,
    Algo::GpoPenalty,
    Algo::GpoClip,
];
const EVAL_EPISODES: usize = 100;

fn main() {
    let (seeds, out, tasks) =
        support::seeds_out_tasks(5, &["cartpole-hard", "inverted-double-pendulum-hard"]);
    std::fs::create_dir_all(&out).unwrap();
    let mut runs = vec![];
    for task in &tasks {
        for algo in ALGOS {
            for seed in 0..seeds {
                let r = support::train(task, algo, seed, None, EVAL_EPISODES);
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
    let mut md = String::new();
    writeln!(
        md,
        "# Continuous control under partial observability (rapier2d)\n"
    )
    .unwrap();
    writeln!(
        md,
        "**Superseded** by [`normalised/normalised.md`](normalised/normalised.md): all six tasks, `-stateless` and `-hard`, teacher-normalised, 10⁶ steps per run, with the paper's MLP learner and the deployable history learner. This table is kept as measured (MLP learners, 3–5·10⁵ steps); it showed that a memoryless learner stays at the failure floor on these variants, which is why the new comparison exists.\n"
    )
    .unwrap();
    writeln!(
        md,
        "Learner (and guider) undiscounted return at the end of training, mean ± sd (n − 1) over {seeds} seeds; \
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
        support::section(&mut md, &out, "continuous", task, &ALGOS, &runs, 1, false);
    }
    std::fs::write(out.join("continuous.md"), &md).unwrap();
    print!("{md}");
}
