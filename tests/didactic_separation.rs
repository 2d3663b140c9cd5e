//! The paper's didactic result in CI, shortened: GPO's learner reaches the optimum where a learner that clones the privileged guider cannot.
//!
//! One seed, 10⁵ env steps (half the budget of `docs/results/didactic.md`),
//! 20 000 sampled evaluation episodes (standard error ≤ 0.007). Thresholds
//! sit between the optimum and the cloning value: TigerDoor-alt 1.0 vs 0.75,
//! TigerDoor 0.9 vs 0.5.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use gpo_train::algo::{Algo, Role};
use gpo_train::config::TrainConfig;
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;

fn learner_return(task: &str, algo: Algo) -> f64 {
    let mut cfg = TrainConfig::defaults(task, algo);
    cfg.total_steps = 100_000;
    cfg.seed = 1;
    cfg.eval_every = 0;
    let mut t = Trainer::new(cfg).unwrap();
    while !t.done() {
        t.step();
    }
    evaluate(&t.agent, task, Role::Learner, 20_000, 99, false)
        .unwrap()
        .mean
}

#[test]
fn tigerdoor_alt_gpo_reaches_the_optimum_cloning_does_not() {
    let gpo = learner_return("tigerdoor-alt", Algo::GpoClip);
    let bc = learner_return("tigerdoor-alt", Algo::PpoBc);
    println!("tigerdoor-alt: gpo-clip {gpo:.4}, ppo-bc {bc:.4}");
    assert!(gpo >= 0.95, "gpo-clip learner {gpo}");
    assert!(bc <= 0.80, "ppo-bc learner {bc}");
}

#[test]
fn tigerdoor_gpo_listens_cloning_guesses() {
    let gpo = learner_return("tigerdoor", Algo::GpoClip);
    let bc = learner_return("tigerdoor", Algo::PpoBc);
    println!("tigerdoor: gpo-clip {gpo:.4}, ppo-bc {bc:.4}");
    assert!(gpo >= 0.85, "gpo-clip learner {gpo}");
    assert!(bc <= 0.60, "ppo-bc learner {bc}");
}
