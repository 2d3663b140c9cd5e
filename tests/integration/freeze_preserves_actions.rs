//! Freezing preserves the learner: the frozen model's actions match the unfrozen checkpoint's learner evaluated in f64.
//!
//! The reference evaluates the checkpoint as trained: the full shared input
//! `[0, o, learner_indicator]`, the normaliser in f64, all outputs, then the
//! deployed slice. Tolerances: MLP actions `|Δ| ≤ 2e-6·(high − low)`; GRU
//! logits `|Δ| ≤ 2e-6·(1 + |logit|)` and the same argmax wherever the
//! reference margin exceeds twice that (measured: 2.4e-7 and 3.1e-7).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use gpo_export::checkpoint::CheckpointView;
use gpo_export::freeze;
use gpo_export::interp::Interpreter;
use gpo_export::reference;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TOL: f64 = 2e-6;

fn obs(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|_| {
            if rng.gen_bool(0.9) {
                rng.gen_range(-3.0..3.0)
            } else {
                rng.gen_range(-50.0..50.0)
            }
        })
        .collect()
}

#[test]
fn mlp_frozen_actions_match_unfrozen_learner() {
    let (view, _) = CheckpointView::load(&support::checkpoint_path("mlp")).unwrap();
    let model = freeze::freeze_file(&support::checkpoint_path("mlp")).unwrap();
    let mut interp = Interpreter::new(&model).unwrap();
    let (low, high) = model.head.limits().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        let o = obs(&mut rng, view.task.obs_dim);
        let o64: Vec<f64> = o.iter().map(|&v| f64::from(v)).collect();
        let want = reference::head(
            &model.head,
            &reference::checkpoint_head_input(&view, &o64, &mut vec![], 2),
        );
        let got = interp.act(&o).unwrap().to_vec();
        for k in 0..2 {
            let err = (f64::from(got[k]) - want[k]).abs() / f64::from(high[k] - low[k]);
            worst = worst.max(err);
            assert!(
                err <= TOL,
                "obs {o:?} action {k}: frozen {} vs checkpoint {}",
                got[k],
                want[k]
            );
        }
    }
    println!("mlp: max |Δaction|/(high − low) = {worst:.3e}");
}

#[test]
fn gru_frozen_actions_match_unfrozen_learner() {
    let (view, _) = CheckpointView::load(&support::checkpoint_path("gru")).unwrap();
    let model = freeze::freeze_file(&support::checkpoint_path("gru")).unwrap();
    let mut interp = Interpreter::new(&model).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (mut worst, mut compared) = (0.0f64, 0usize);
    for _ in 0..500 {
        interp.reset();
        let mut state = vec![];
        for _ in 0..20 {
            let o = obs(&mut rng, view.task.obs_dim);
            let o64: Vec<f64> = o.iter().map(|&v| f64::from(v)).collect();
            let want = reference::checkpoint_head_input(&view, &o64, &mut state, 3);
            let got = interp.head_input(&o).unwrap().to_vec();
            for (g, w) in got.iter().zip(&want) {
                let err = (f64::from(*g) - w).abs() / (1.0 + w.abs());
                worst = worst.max(err);
                assert!(err <= TOL, "logit {g} vs {w}");
            }
            let mut sorted = want.clone();
            sorted.sort_by(|a, b| b.total_cmp(a));
            if sorted[0] - sorted[1] > 2.0 * TOL * (1.0 + sorted[0].abs()) {
                compared += 1;
                let best = want
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .unwrap()
                    .0;
                assert_eq!(gpo_runtime::head::argmax_slice(&got), best);
            }
        }
    }
    assert!(
        compared > 9_000,
        "only {compared} of 10000 steps had a clear argmax"
    );
    println!("gru: max |Δlogit|/(1 + |logit|) = {worst:.3e}, argmax compared on {compared} steps");
}

#[test]
fn guider_and_privileged_inputs_are_gone() {
    let model = freeze::freeze_file(&support::checkpoint_path("mlp")).unwrap();
    // Learner input is the 8 raw observations only (4 privileged + indicator folded away).
    assert_eq!(model.obs_dim, 8);
    let text = String::from_utf8(model.to_bytes().unwrap()).unwrap();
    assert!(!text.contains("guider") && !text.contains("normalizer"));
    let gru = freeze::freeze_file(&support::checkpoint_path("gru")).unwrap();
    assert_eq!(gru.obs_dim, 6);
    assert_eq!(
        gru.layers.len(),
        5,
        "normalize (clip kept), dense, leaky_relu, gru, dense"
    );
}
