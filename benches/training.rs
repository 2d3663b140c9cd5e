//! Training throughput, learning included: `gpo-clip` vs `ppo-asym` on TigerDoor, `cartpole-hard`, `repeat-previous-easy` and `cartpole-stateless` (GRU learners), in one process.
//!
//! `cargo bench --bench training [-- TASK]`. The two trainers alternate iteration by
//! iteration, so load from the rest of the machine falls on both alike;
//! the figure to quote is the ratio of time per environment step.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use gpo_train::algo::Algo;
use gpo_train::config::{Learner, TrainConfig};
use gpo_train::trainer::Trainer;

// As the CLI (see src/main.rs).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Forward + backward of a 2×64 MLP on a 1024-sample minibatch: one batched
/// pass vs 1024 single-sample passes (what a per-sample loop would cost).
fn batched_vs_loop() {
    use gpo_train::nets::{Act, Mlp};
    use nalgebra::DMatrix;
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut net = Mlp::new(&mut rng, 16, &[64, 64], 4, Act::Tanh, 1.0);
    let x = DMatrix::from_fn(16, 1024, |r, c| ((r * 31 + c * 17) % 13) as f64 * 0.1 - 0.6);
    let dy = DMatrix::from_element(4, 1024, 1e-3);
    let reps = 50;
    let start = Instant::now();
    for _ in 0..reps {
        net.zero_grad();
        let (_, cache) = net.forward(&x);
        std::hint::black_box(net.backward(&cache, &dy));
    }
    let batched = start.elapsed() / reps;
    let start = Instant::now();
    for _ in 0..reps {
        net.zero_grad();
        for c in 0..1024 {
            let xc = x.columns(c, 1).into_owned();
            let (_, cache) = net.forward(&xc);
            std::hint::black_box(net.backward(&cache, &dy.columns(c, 1).into_owned()));
        }
    }
    let looped = start.elapsed() / reps;
    println!("2×64 MLP forward+backward, 1024 samples: batched {batched:?}, per-sample loop {looped:?} ({:.1}× slower)", looped.as_secs_f64() / batched.as_secs_f64());
}

/// Forward + backward through time of the default recurrent learner
/// (encoder 64 → GRU 64 → 64) over a minibatch of 8 sequences × 64 steps,
/// against a 2×64 MLP on the same 512 columns: what the recurrence costs.
fn gru_vs_mlp() {
    use gpo_train::nets::{Act, Mlp, RecurrentNet, Seq};
    use nalgebra::DMatrix;
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let act = Act::LeakyRelu { alpha: 0.01 };
    let mut gru = RecurrentNet::new(&mut rng, 8, &[64], 64, &[64], 4, act, 1.0);
    let mut mlp = Mlp::new(&mut rng, 8, &[64, 64], 4, act, 1.0);
    let (t, b) = (64, 8);
    let x = DMatrix::from_fn(8, t * b, |r, c| ((r * 31 + c * 17) % 13) as f64 * 0.1 - 0.6);
    let dy = DMatrix::from_element(4, t * b, 1e-3);
    let seq = Seq {
        steps: t,
        width: b,
        reset: (0..t * b).map(|i| i % 51 == 0).collect(),
        h0: DMatrix::zeros(64, b),
    };
    let reps = 30;
    let (mut g, mut m) = (Duration::ZERO, Duration::ZERO);
    // Interleaved, so the machine's other load falls on both.
    for _ in 0..reps {
        let start = Instant::now();
        let (_, cache) = gru.forward(&x, &seq);
        std::hint::black_box(gru.backward(&cache, &dy));
        g += start.elapsed();
        let start = Instant::now();
        let (_, cache) = mlp.forward(&x);
        std::hint::black_box(mlp.backward(&cache, &dy));
        m += start.elapsed();
    }
    println!(
        "GRU-64 learner forward+BPTT, 8 sequences × 64 steps: {:?}; 2×64 MLP on the same 512 columns: {:?} ({:.1}×)",
        g / reps,
        m / reps,
        g.as_secs_f64() / m.as_secs_f64()
    );
}

/// Interleaves `gpo-clip` and `ppo-asym` on `task` (task defaults, no
/// evaluation) for `iterations` iterations each; prints steps/s, where the
/// time went, and the ratio of time per env step.
fn compare(task: &str, learner: Option<Learner>, iterations: usize) {
    let make = |algo| {
        let mut c = TrainConfig::defaults(task, algo);
        if let Some(kind) = learner {
            c.set_learner(kind, None);
        }
        c.total_steps = u64::MAX / 2;
        c.eval_every = 0;
        Trainer::new(c).unwrap()
    };
    // (algo, trainer, wall time, rollout seconds, update seconds)
    let mut trainers = [
        (Algo::GpoClip, make(Algo::GpoClip), Duration::ZERO, 0.0, 0.0),
        (Algo::PpoAsym, make(Algo::PpoAsym), Duration::ZERO, 0.0, 0.0),
    ];
    for _ in 0..iterations {
        for (_, t, spent, roll, upd) in trainers.iter_mut() {
            let start = Instant::now();
            let m = t.step();
            *spent += start.elapsed();
            *roll += m.seconds.rollout;
            *upd += m.seconds.update;
        }
    }
    let rate = |i: usize| trainers[i].1.env_steps() as f64 / trainers[i].2.as_secs_f64();
    println!(
        "{task}{} ({} hidden, {} envs × {} steps, {} epochs × {} minibatches):",
        learner.map_or(String::new(), |l| format!(" with a {l:?} learner")),
        trainers[0]
            .1
            .cfg
            .hidden
            .iter()
            .map(|h| h.to_string())
            .collect::<Vec<_>>()
            .join("×"),
        trainers[0].1.cfg.num_envs,
        trainers[0].1.cfg.unroll,
        trainers[0].1.cfg.epochs,
        trainers[0].1.cfg.minibatches
    );
    for (i, (algo, t, _, roll, upd)) in trainers.iter().enumerate() {
        println!(
            "  {:<10} {:>8} env steps  {:>9.0} env steps/s  (rollout {:.0}%, update {:.0}%)",
            algo.name(),
            t.env_steps(),
            rate(i),
            100.0 * roll / (roll + upd),
            100.0 * upd / (roll + upd),
        );
    }
    println!(
        "  time per env step, gpo-clip / ppo-asym: {:.3}",
        rate(1) / rate(0)
    );
}

fn main() {
    batched_vs_loop();
    gru_vs_mlp();
    let filter = std::env::args().nth(1).filter(|a| !a.starts_with('-'));
    // The recurrent path twice: a memory task, and a rapier task whose
    // learner is switched to a GRU (as `--learner gru` does).
    for (task, learner, iterations) in [
        ("tigerdoor", None, 60),
        ("cartpole-hard", None, 60),
        ("repeat-previous-easy", None, 30),
        ("cartpole-stateless", Some(Learner::Gru), 30),
    ] {
        if filter.as_deref().is_none_or(|f| task.contains(f)) {
            compare(task, learner, iterations);
        }
    }
}
