//! Certificates of history controllers: bounded over the stacked box of their window, exactly, and never contradicted.
//!
//! A history model acts on its last `k` observations; `certify` bounds the
//! memoryless model over the window on the per-step box repeated `k` times.
//! These tests check that (1) every window the controller can hold while
//! its observations stay in the box gets an action inside the certified
//! range, (2) a property the box cannot keep is refuted with a window the
//! history controller really reaches, and (3) the reported box is the
//! stacked one.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use gpo_export::interp::{Action, Interpreter};
use gpo_export::model::{ActionHead, Model, Provenance};
use gpo_export::network::Layer;
use gpo_verify::bounds::{certify, Options, Property, Status};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random history model: window `k` of `d` observations, `k·d → 12 → 1`
/// with `act`, a Gaussian-mean head clipped at ±50 (so the limits bind only
/// where the network's own range does).
fn model(seed: u64, d: usize, k: usize, act: Layer) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut dense = |i: usize, o: usize| Layer::Dense {
        weight: (0..o)
            .map(|_| (0..i).map(|_| rng.gen_range(-1.0f32..1.0)).collect())
            .collect(),
        bias: (0..o).map(|_| rng.gen_range(-0.3f32..0.3)).collect(),
    };
    let layers = vec![dense(k * d, 12), act, dense(12, 1)];
    Model::new(
        Provenance {
            checkpoint_sha256: "0".repeat(64),
            task: "random-history".into(),
            algo: "none".into(),
            seed,
            env_steps: 0,
        },
        d,
        layers,
        ActionHead::GaussianMean {
            low: vec![-50.0],
            high: vec![50.0],
        },
    )
    .with_history(k)
}

fn property(lo: &[f64], hi: &[f64], low: f32, high: f32) -> Property {
    Property {
        name: "p".into(),
        action: 0,
        low,
        high,
        obs_low: lo.to_vec(),
        obs_high: hi.to_vec(),
        required: true,
    }
}

fn act(interp: &mut Interpreter, obs: &[f32]) -> f32 {
    match interp.act(obs).unwrap() {
        Action::Continuous(v) => v[0],
        Action::Discrete(i) => i as f32,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    /// Episodes of in-box observations, with resets, never leave the certified range.
    #[test]
    fn every_reachable_window_acts_inside_the_certified_range(
        seed in 0u64..1000, d in 1usize..4, k in 2usize..6, relu in any::<bool>(),
    ) {
        let act_layer = if relu { Layer::Relu } else { Layer::Tanh };
        let m = model(seed, d, k, act_layer);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 5);
        let lo: Vec<f64> = (0..d).map(|_| rng.gen_range(-1.0..0.0)).collect();
        let hi: Vec<f64> = lo.iter().map(|l| l + rng.gen_range(0.01..1.0)).collect();
        let r = certify(&m, &property(&lo, &hi, -50.0, 50.0), &Options::default()).unwrap();
        // The reported box is the per-step box once per slot.
        prop_assert_eq!(r.property.obs_low.len(), k * d);
        prop_assert_eq!(&r.property.obs_low[(k - 1) * d..], &lo[..]);
        prop_assert_eq!(&r.property.obs_high[..d], &hi[..]);
        prop_assert!(r.hidden_box.is_none(), "a window is not a hidden state");
        let [blo, bhi] = r.bounds.best();
        let mut interp = Interpreter::new(&m).unwrap();
        for step in 0..300 {
            if step % 37 == 0 {
                interp.reset();
            }
            let obs: Vec<f32> = lo
                .iter()
                .zip(&hi)
                .map(|(l, h)| {
                    // Corners as often as interiors: where bounds are tight.
                    let t: f64 = match rng.gen_range(0..3) {
                        0 => 0.0,
                        1 => 1.0,
                        _ => rng.gen_range(0.0..1.0),
                    };
                    // f32 rounding must not leave the f64 box.
                    let v = (l + t * (h - l)) as f32;
                    if f64::from(v) < *l {
                        v.next_up_compat()
                    } else if f64::from(v) > *h {
                        v.next_down_compat()
                    } else {
                        v
                    }
                })
                .collect();
            let a = act(&mut interp, &obs);
            prop_assert!(a >= blo && a <= bhi, "step {step}: action {a} outside [{blo}, {bhi}]");
        }
    }
}

/// `f32::next_up`/`next_down` without the MSRV-1.86 methods.
trait NextCompat {
    fn next_up_compat(self) -> Self;
    fn next_down_compat(self) -> Self;
}

impl NextCompat for f32 {
    fn next_up_compat(self) -> f32 {
        if self == 0.0 {
            f32::from_bits(1)
        } else if self > 0.0 {
            f32::from_bits(self.to_bits() + 1)
        } else {
            f32::from_bits(self.to_bits() - 1)
        }
    }
    fn next_down_compat(self) -> f32 {
        -(-self).next_up_compat()
    }
}

/// A property the box cannot keep is refuted by a window, and pushing that
/// window's observations through the history controller from an episode
/// start reproduces the offending action bit for bit.
#[test]
fn a_refuted_property_names_a_window_the_controller_reaches() {
    let (d, k) = (2, 3);
    let m = model(3, d, k, Layer::Relu);
    let (lo, hi) = (vec![-1.0, -1.0], vec![1.0, 1.0]);
    let r = certify(&m, &property(&lo, &hi, -50.0, 50.0), &Options::default()).unwrap();
    let [_, top] = r.bounds.best();
    // Limits below what the network reaches: there is a counterexample.
    let p = property(&lo, &hi, -50.0, top / 4.0);
    let r = certify(&m, &p, &Options::default()).unwrap();
    let Status::Violated { counterexample } = r.status else {
        panic!("{:?}", r.status)
    };
    assert_eq!(counterexample.obs.len(), k * d);
    let mut interp = Interpreter::new(&m).unwrap();
    interp.reset();
    let mut a = f32::NAN;
    // The first push fills the window with the oldest slot; then one push per slot.
    for slot in counterexample.obs.chunks(d) {
        a = act(&mut interp, slot);
    }
    assert_eq!(interp.window(), &counterexample.obs[..]);
    assert_eq!(a.to_bits(), counterexample.action.to_bits());
    assert!(a > p.high);
    for (v, (l, h)) in counterexample
        .obs
        .iter()
        .zip(r.property.obs_low.iter().zip(&r.property.obs_high))
    {
        assert!(f64::from(*v) >= *l && f64::from(*v) <= *h);
    }
}
