//! The paper's didactic result in CI, shortened: GPO's learner reaches the optimum where a learner that clones the privileged guider cannot.
//!
//! One seed at the table's budget (2·10⁵ env steps, `docs/results/didactic.md`),
//! 20 000 sampled evaluation episodes (standard error ≤ 0.007). GPO-naive is
//! the paper's "through supervision alone" case: its learner never sees a
//! reward, only the guider that backtracking keeps imitable, while PPO+BC's
//! learner clones an unconstrained guider. Thresholds sit between the optimum
//! and the cloning value: TigerDoor-alt 1.0 vs 0.75, TigerDoor 0.9 vs 0.5.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use gpo_train::algo::{Algo, Role};
use gpo_train::config::TrainConfig;
use gpo_train::env::TaskRef;
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;

fn learner_return(task: &str, algo: Algo) -> f64 {
    let mut cfg = TrainConfig::defaults(task, algo);
    cfg.seed = 0;
    cfg.eval_every = 0;
    let mut t = Trainer::new(cfg).unwrap();
    while !t.done() {
        t.step();
    }
    evaluate(
        &t.agent,
        TaskRef::new(task),
        Role::Learner,
        20_000,
        99,
        false,
    )
    .unwrap()
    .mean
}

#[test]
fn tigerdoor_alt_gpo_reaches_the_optimum_cloning_does_not() {
    let gpo = learner_return("tigerdoor-alt", Algo::GpoNaive);
    let bc = learner_return("tigerdoor-alt", Algo::PpoBc);
    println!("tigerdoor-alt: gpo-naive {gpo:.4}, ppo-bc {bc:.4}");
    assert!(gpo >= 0.95, "gpo-naive learner {gpo}");
    assert!(bc <= 0.80, "ppo-bc learner {bc}");
}

#[test]
fn tigerdoor_gpo_listens_cloning_guesses() {
    let gpo = learner_return("tigerdoor", Algo::GpoNaive);
    let bc = learner_return("tigerdoor", Algo::PpoBc);
    println!("tigerdoor: gpo-naive {gpo:.4}, ppo-bc {bc:.4}");
    assert!(gpo >= 0.85, "gpo-naive learner {gpo}");
    assert!(bc <= 0.60, "ppo-bc learner {bc}");
}
