//! Train → export: the frozen model's interpreter picks the trainer's own (deterministic) learner actions on evaluation episodes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::cell::RefCell;

use gpo_export::freeze;
use gpo_export::interp::{Action, Interpreter};
use gpo_train::algo::{Algo, Role};
use gpo_train::config::{Learner, TrainConfig};
use gpo_train::env::TaskRef;
use gpo_train::eval::evaluate_with;
use gpo_train::trainer::Trainer;

/// Trains GPO-clip on `task` for `steps` (seed 5), saves the checkpoint and freezes it.
fn train_and_freeze(task: &str, steps: u64) -> (Trainer, gpo_export::model::Model) {
    let mut cfg = TrainConfig::defaults(task, Algo::GpoClip);
    // The feed-forward learner on the current observation, whatever the
    // task defaults to (the history learner has its own tests).
    cfg.set_learner(Learner::Mlp, None);
    cfg.total_steps = steps;
    cfg.seed = 5;
    cfg.eval_every = 0;
    let mut t = Trainer::new(cfg).unwrap();
    while !t.done() {
        t.step();
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("checkpoint.json");
    t.checkpoint().save(&path).unwrap();
    let model = freeze::freeze_file(&path).unwrap();
    (t, model)
}

fn train_export_compare(task: &str, steps: u64) -> (usize, f64) {
    let (t, model) = train_and_freeze(task, steps);
    assert_eq!(
        model.obs_dim, t.spec.obs_dim,
        "the frozen learner reads the raw observation only"
    );
    let interp = RefCell::new(Interpreter::new(&model).unwrap());
    let compared = RefCell::new(0usize);
    let result = evaluate_with(
        &t.agent,
        TaskRef::new(task),
        Role::Learner,
        300,
        77,
        true,
        &mut |o, p, x, active| {
            for b in (0..o.ncols()).filter(|&b| active[b]) {
                let obs: Vec<f32> = o.column(b).iter().map(|v| *v as f32).collect();
                let mut logits: Vec<f64> = p.column(b).iter().copied().collect();
                let trainer_action = x[(0, b)] as usize;
                logits.sort_by(|a, b| b.total_cmp(a));
                let got = interp.borrow_mut().act(&obs).unwrap();
                // f32 rounding may only flip a choice between near-equal logits.
                if logits[0] - logits[1] > 1e-4 {
                    assert_eq!(got, Action::Discrete(trainer_action), "{task}: obs {obs:?}");
                    *compared.borrow_mut() += 1;
                }
            }
        },
    )
    .unwrap();
    (compared.into_inner(), result.mean)
}

#[test]
fn exported_learner_acts_as_the_trainer_on_tigerdoor_alt() {
    let (compared, mean) = train_export_compare("tigerdoor-alt", 60_000);
    assert_eq!(compared, 300, "every step compared");
    // Deterministic learner on TigerDoor-alt should open left: 1.0 expected.
    assert!(mean > 0.85, "deterministic learner return {mean}");
}

#[test]
fn exported_learner_acts_as_the_trainer_on_tigerdoor() {
    let (compared, _) = train_export_compare("tigerdoor", 60_000);
    assert!(
        compared >= 550,
        "listen-then-open episodes give ≥ 2 compared steps each: {compared}"
    );
}

#[test]
fn exported_learner_acts_as_the_trainer_on_a_rapier_task() {
    let task = "cartpole-hard";
    let (t, model) = train_and_freeze(task, 20_000);
    assert_eq!(model.obs_dim, 2, "positions only: [x, θ]");
    let interp = RefCell::new(Interpreter::new(&model).unwrap());
    let worst = RefCell::new(0.0f64);
    let compared = RefCell::new(0usize);
    evaluate_with(
        &t.agent,
        TaskRef::new(task),
        Role::Learner,
        8,
        3,
        true,
        &mut |o, _p, x, active| {
            for b in (0..o.ncols()).filter(|&b| active[b]) {
                let obs: Vec<f32> = o.column(b).iter().map(|v| *v as f32).collect();
                // The trainer's action in force units: tanh of the mode (limits ±1).
                let want = x[(0, b)].tanh();
                let Action::Continuous(got) = interp.borrow_mut().act(&obs).unwrap() else {
                    panic!("continuous head expected");
                };
                let err = (f64::from(got[0]) - want).abs();
                let mut w = worst.borrow_mut();
                *w = w.max(err);
                *compared.borrow_mut() += 1;
            }
        },
    )
    .unwrap();
    let (worst, compared) = (worst.into_inner(), compared.into_inner());
    eprintln!("{task}: {compared} steps, worst |Δaction| {worst:.2e}");
    assert!(compared > 100, "{compared}");
    // f32 weights against the trainer's f64: a few ULP of an O(1) action.
    assert!(worst < 1e-5, "worst action difference {worst}");
}
