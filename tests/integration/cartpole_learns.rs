//! CI check that training on a rapier task works: GPO-clip balances the cart-pole far beyond chance.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use gpo_train::algo::{Algo, Role};
use gpo_train::config::TrainConfig;
use gpo_train::env::{self, TaskRef};
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Mean return of uniformly random forces over `episodes` episodes.
fn random_policy_return(episodes: usize) -> f64 {
    let mut e = env::make("cartpole", episodes, 7, None).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut ret = vec![0.0; episodes];
    let mut live = vec![true; episodes];
    while live.iter().any(|l| *l) {
        let a = DMatrix::from_fn(1, episodes, |_, _| rng.gen_range(-1.0..1.0));
        let s = e.step(&a);
        for j in 0..episodes {
            if live[j] {
                ret[j] += s.reward[j];
                live[j] = !(s.terminated[j] || s.truncated[j]);
            }
        }
    }
    ret.iter().sum::<f64>() / episodes as f64
}

#[test]
fn gpo_clip_learns_to_balance_the_cartpole() {
    let random = random_policy_return(200);
    let mut cfg = TrainConfig::defaults("cartpole", Algo::GpoClip);
    cfg.total_steps = 150_000;
    cfg.eval_every = 0;
    let mut t = Trainer::new(cfg).unwrap();
    while !t.done() {
        t.step();
    }
    let learner = evaluate(
        &t.agent,
        TaskRef::new("cartpole"),
        Role::Learner,
        50,
        3,
        false,
    )
    .unwrap()
    .mean;
    eprintln!(
        "cartpole: random policy {random:.1}, GPO-clip learner {learner:.1} after 1.5e5 steps"
    );
    // Random forces last about 20 steps (±10 per episode): a mean of 80 over
    // 50 episodes is more than twenty standard errors away from chance.
    assert!(random < 40.0, "random policy {random}");
    assert!(
        learner > 80.0 && learner > 4.0 * random,
        "learner {learner} vs random {random}"
    );
}
