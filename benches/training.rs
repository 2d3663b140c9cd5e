//! Training throughput, learning included: `gpo-clip` vs `ppo-asym` on TigerDoor, in one process.
//!
//! `cargo bench --bench training`. The two trainers alternate iteration by
//! iteration, so load from the rest of the machine falls on both alike;
//! the figure to quote is the ratio of time per environment step.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use gpo_train::algo::Algo;
use gpo_train::config::TrainConfig;
use gpo_train::trainer::Trainer;

fn main() {
    let iterations = 60;
    let make = |algo| {
        let mut c = TrainConfig::defaults("tigerdoor", algo);
        c.total_steps = u64::MAX / 2;
        c.eval_every = 0;
        Trainer::new(c).unwrap()
    };
    let mut trainers = [
        (Algo::GpoClip, make(Algo::GpoClip), Duration::ZERO),
        (Algo::PpoAsym, make(Algo::PpoAsym), Duration::ZERO),
    ];
    for _ in 0..iterations {
        for (_, t, spent) in trainers.iter_mut() {
            let start = Instant::now();
            t.step();
            *spent += start.elapsed();
        }
    }
    let rate = |i: usize| {
        let (_, t, spent): &(Algo, Trainer, Duration) = &trainers[i];
        t.env_steps() as f64 / spent.as_secs_f64()
    };
    for (i, (algo, t, _)) in trainers.iter().enumerate() {
        println!(
            "{:<10} {:>8} env steps  {:>9.0} env steps/s",
            algo.name(),
            t.env_steps(),
            rate(i)
        );
    }
    println!(
        "time per env step, gpo-clip / ppo-asym: {:.3}",
        rate(1) / rate(0)
    );
}
