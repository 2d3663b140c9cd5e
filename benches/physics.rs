//! Environment-only throughput of every rapier task: one world on one core, and a batch of 64 stepped by rayon.
//!
//! `cargo bench --bench physics`. Actions are fixed pseudo-random forces;
//! episodes reset as in training. The batch figure is what a rollout gets;
//! its ratio to the single-world figure shows what the second core adds.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use gpo_export::checkpoint::ActionSpace;
use gpo_train::env;
use nalgebra::DMatrix;

/// Steps/s of `envs` worlds of `task` on a pool of `threads`, over at least `min` of wall time.
fn rate(task: &str, envs: usize, threads: usize, min: Duration) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut e = env::make(task, envs, 0, None).unwrap();
        let dim = match &e.spec().action {
            ActionSpace::Continuous { low, .. } => low.len(),
            ActionSpace::Discrete { .. } => 1,
        };
        let acts: Vec<DMatrix<f64>> = (0..16)
            .map(|k| {
                DMatrix::from_fn(dim, envs, |i, j| {
                    ((k * 13 + i * 7 + j * 3) as f64 * 0.61).sin()
                })
            })
            .collect();
        for a in &acts {
            e.step(a);
        }
        let start = Instant::now();
        let mut steps = 0usize;
        while start.elapsed() < min {
            for a in &acts {
                e.step(a);
                steps += envs;
            }
        }
        steps as f64 / start.elapsed().as_secs_f64()
    })
}

fn main() {
    let min = Duration::from_millis(1500);
    println!(
        "{:<26} {:>14} {:>18} {:>7}",
        "task", "1 world (µs)", "64 worlds, 2 thr/s", "ratio"
    );
    for info in gpo_train::env::physics::infos() {
        let task = &format!("{}-hard", info.name);
        let one = rate(task, 1, 1, min);
        let batch = rate(task, 64, 2, min);
        println!(
            "{task:<26} {:>14.2} {:>18.0} {:>7.2}",
            1e6 / one,
            batch,
            batch / one
        );
    }
}
