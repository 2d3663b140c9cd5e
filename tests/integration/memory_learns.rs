//! CI check that recurrent training works: a GRU learner remembers on repeat-previous-easy, where no memoryless policy beats chance.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use gpo_train::algo::{Algo, Role};
use gpo_train::config::TrainConfig;
use gpo_train::env::TaskRef;
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;

fn learner_return(cfg: TrainConfig) -> f64 {
    let task = cfg.task.clone();
    let mut t = Trainer::new(cfg).unwrap();
    while !t.done() {
        t.step();
    }
    evaluate(&t.agent, TaskRef::new(&task), Role::Learner, 100, 11, true)
        .unwrap()
        .mean
}

#[test]
fn gpo_clip_with_a_gru_learner_remembers_the_card_shown_three_steps_ago() {
    let mut cfg = TrainConfig::defaults("repeat-previous-easy", Algo::GpoClip);
    cfg.total_steps = 100_000;
    cfg.eval_every = 0;
    assert!(
        cfg.memory.is_some(),
        "memory tasks default to a GRU learner"
    );
    let mut ff = cfg.clone();
    ff.set_learner(gpo_train::config::Learner::Mlp, None);
    ff.total_steps = 40_000;
    let gru = learner_return(cfg);
    let memoryless = learner_return(ff);
    eprintln!(
        "repeat-previous-easy: GRU learner {gru:.3}, feed-forward learner {memoryless:.3} (max 1)"
    );
    // The scored suit is (almost) independent of the one on show, so a
    // memoryless policy is right a quarter of the time at best: 2·¼ − 1 =
    // −0.5 (±0.14 per episode, ±0.014 over 100; drawing without
    // replacement makes repeating the shown suit slightly worse).
    assert!(memoryless < -0.4, "feed-forward {memoryless}");
    assert!(gru > 0.5, "GRU {gru}");
}

#[test]
fn the_papers_popgym_network_is_one_config_file_away() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/docs/configs/popgym-paper.toml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let base = TrainConfig::defaults("repeat-previous-hard", Algo::GpoClip);
    let mut cfg = TrainConfig::with_toml(&base, &text, path).unwrap();
    assert_eq!(cfg.memory, Some(gpo_train::config::MemoryNet::paper()));
    assert_eq!((cfg.epochs, cfg.minibatches, cfg.lr), (30, 8, 5e-5));
    // One small iteration of that network (the shapes, not the budget).
    cfg.num_envs = 8;
    cfg.unroll = 16;
    cfg.epochs = 1;
    cfg.total_steps = 128;
    cfg.eval_every = 0;
    let mut t = Trainer::new(cfg).unwrap();
    let m = t.step();
    assert!(m.stats.grad_norm.is_finite() && m.stats.grad_norm > 0.0);
    let layers = t.agent.policy_section().learner.network.layers;
    let gru = layers.iter().find_map(|l| l.gru_hidden());
    assert_eq!(gru, Some(256));
}
