//! Soundness of the bound methods on random networks and boxes (proptest).
//!
//! Every sampled and every searched output of the f32 runtime lies inside
//! every method's bounds; with the same intermediate bounds the LP is at
//! least as tight as the linear bounds, and those at least as tight as IBP
//! where they are built on it; branch and bound never certifies a property
//! the counterexample search refuted.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use gpo_export::interp::{Action, Interpreter};
use gpo_export::model::{ActionHead, Model, Provenance, MODEL_FORMAT, MODEL_VERSION};
use gpo_export::network::Layer;
use gpo_verify::bounds::attack::{self, Probe};
use gpo_verify::bounds::ibp::Bounds;
use gpo_verify::bounds::lp::LpStats;
use gpo_verify::bounds::net::Net;
use gpo_verify::bounds::{bound, certify, Options, Property, Status};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The leaky-ReLU and ELU α of the soundness checklist: negative (not
/// monotone), zero, small, one and above one (leaky ReLU is then concave).
const ALPHAS: [f32; 5] = [-0.5, 0.0, 0.1, 1.0, 2.0];
const ACTIVATIONS: usize = 14;

fn activation(i: usize) -> Layer {
    match i % ACTIVATIONS {
        0 => Layer::Relu,
        i @ 1..=5 => Layer::LeakyRelu {
            alpha: ALPHAS[i - 1],
        },
        6 => Layer::Tanh,
        7 => Layer::Sigmoid,
        8 => Layer::Silu,
        i @ 9..=13 => Layer::Elu {
            alpha: ALPHAS[i - 9],
        },
        _ => Layer::Tanh,
    }
}

/// A random MLP `d → w → w → a` (optionally with a clipping normaliser in front).
fn model(
    seed: u64,
    d: usize,
    w: usize,
    a: usize,
    act: usize,
    normalize: bool,
    tanh_head: bool,
) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut dense = |i: usize, o: usize| Layer::Dense {
        weight: (0..o)
            .map(|_| {
                (0..i)
                    .map(|_| rng.gen_range(-1.0f32..1.0) * (2.0 / i as f32).sqrt())
                    .collect()
            })
            .collect(),
        bias: (0..o).map(|_| rng.gen_range(-0.3f32..0.3)).collect(),
    };
    let mut layers = Vec::new();
    if normalize {
        layers.push(Layer::Normalize {
            mean: vec![0.2; d],
            inv_std: vec![1.5; d],
            clip: Some(2.0),
        });
    }
    layers.extend([
        dense(d, w),
        activation(act),
        dense(w, w),
        activation(act + 1),
        dense(w, a),
    ]);
    let (low, high) = (vec![-2.0; a], vec![2.0; a]);
    Model {
        format: MODEL_FORMAT.into(),
        version: MODEL_VERSION,
        provenance: Provenance {
            checkpoint_sha256: "0".repeat(64),
            task: "random".into(),
            algo: "none".into(),
            seed,
            env_steps: 0,
        },
        obs_dim: d,
        layers,
        head: if tanh_head {
            ActionHead::TanhGaussianMean { low, high }
        } else {
            ActionHead::GaussianMean { low, high }
        },
        obs_names: vec![],
        action_names: vec![],
        history: None,
        normalisation: None,
    }
}

fn region(seed: u64, d: usize, width: f64) -> Bounds {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 77);
    let lo: Vec<f64> = (0..d).map(|_| rng.gen_range(-2.0..2.0)).collect();
    let hi = lo.iter().map(|l| l + rng.gen_range(0.0..width)).collect();
    Bounds { lo, hi }
}

/// The runtime's pre-head value `k` and action `k` at `x`.
fn run(interp: &mut Interpreter, x: &[f64], k: usize) -> (f64, f32) {
    let obs: Vec<f32> = x.iter().map(|v| *v as f32).collect();
    let y = f64::from(interp.head_input(&obs).unwrap()[k]);
    let a = match interp.act(&obs).unwrap() {
        Action::Continuous(v) => v[k],
        Action::Discrete(i) => i as f32,
    };
    (y, a)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn samples_lie_inside_every_method(seed in any::<u64>(), act in 0usize..ACTIVATIONS, normalize in any::<bool>(),
                                       tanh_head in any::<bool>(), width in 0.0f64..3.0) {
        let (d, w, a) = (3, 8, 2);
        let m = model(seed, d, w, a, act, normalize, tanh_head);
        let net = Net::from_model(&m);
        let r = region(seed, d, width);
        let opts = Options::default();
        let mut interp = Interpreter::new(&m).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for k in 0..a {
            let mut stats = LpStats::default();
            let b = bound(&net, &r, k, &opts, &mut stats);
            let crown = b.crown.unwrap();
            let lp = b.lp.clone().unwrap().unwrap();
            // Tightness order on the pre-head value.
            prop_assert!(crown.pre_head[0] >= b.ibp.pre_head[0] - 1e-9 && crown.pre_head[1] <= b.ibp.pre_head[1] + 1e-9);
            prop_assert!(lp.pre_head[0] >= crown.pre_head[0] - 1e-9 && lp.pre_head[1] <= crown.pre_head[1] + 1e-9,
                "lp {:?} vs crown {:?}", lp.pre_head, crown.pre_head);
            let mut points: Vec<Vec<f64>> = (0..300).map(|_| (0..d).map(|i| rng.gen_range(r.lo[i]..=r.hi[i])).collect()).collect();
            for c in 0..(1 << d) {
                points.push((0..d).map(|i| if (c >> i) & 1 == 1 { r.hi[i] } else { r.lo[i] }).collect());
            }
            // Optimised slopes: never looser than the linear bounds.
            let alpha = b.alpha_crown.unwrap_or(crown);
            prop_assert!(alpha.pre_head[0] >= crown.pre_head[0] && alpha.pre_head[1] <= crown.pre_head[1]);
            // Projected gradient ascent cannot leave any method's action bounds either.
            for mb in [b.ibp, crown, alpha, lp] {
                let mut probe = Probe { interp: &mut interp, k, rows: None, hidden: vec![], evaluations: 0 };
                let escaped = attack::search(&mut probe, &r, mb.action[0], mb.action[1], 32, 20, seed);
                prop_assert!(escaped.is_none(), "search left {:?}: {escaped:?}", mb.action);
            }
            for x in &points {
                let (y, act_k) = run(&mut interp, x, k);
                for (name, mb) in [("ibp", b.ibp), ("crown", crown), ("alpha-crown", alpha), ("lp", lp)] {
                    prop_assert!(y >= mb.pre_head[0] && y <= mb.pre_head[1], "{name} pre-head {:?} misses {y} at {x:?}", mb.pre_head);
                    prop_assert!(act_k >= mb.action[0] && act_k <= mb.action[1], "{name} action {:?} misses {act_k}", mb.action);
                }
            }
        }
    }

    #[test]
    fn bab_never_certifies_a_refuted_property(seed in any::<u64>(), act in 0usize..ACTIVATIONS) {
        let (d, w, a) = (2, 6, 1);
        let m = model(seed, d, w, a, act, false, true);
        let r = region(seed, d, 2.0);
        let mut interp = Interpreter::new(&m).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // The limits sit strictly inside the sampled range of actions.
        let acts: Vec<f32> = (0..200).map(|_| {
            let x: Vec<f64> = (0..d).map(|i| rng.gen_range(r.lo[i]..=r.hi[i])).collect();
            run(&mut interp, &x, 0).1
        }).collect();
        let (mn, mx) = acts.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        prop_assume!(mx - mn > 1e-3);
        let p = Property { name: "inside".into(), action: 0, low: mn + 0.25 * (mx - mn), high: mx - 0.25 * (mx - mn),
                           obs_low: r.lo.clone(), obs_high: r.hi.clone(), required: true };
        for attack in [true, false] {
            // Without the search, branch and bound can only fail to prove (budget kept small).
            let opts = Options { attack, max_branches: if attack { 200 } else { 24 }, time_limit_s: 5.0, ..Options::default() };
            let res = certify(&m, &p, &opts).unwrap();
            match &res.status {
                Status::Certified { by } => prop_assert!(false, "certified by {by} a property sampling refutes"),
                Status::Violated { counterexample } => {
                    // Re-run: the action really leaves the limits.
                    let (_, a) = run(&mut interp, &counterexample.obs.iter().map(|v| f64::from(*v)).collect::<Vec<_>>(), 0);
                    prop_assert_eq!(a.to_bits(), counterexample.action.to_bits());
                    prop_assert!(a < p.low || a > p.high);
                }
                Status::Unknown { .. } => prop_assert!(!attack, "the search should find what sampling found"),
            }
        }
    }
}

/// The f32 corners of a box, and for wide boxes random f32 points inside it.
fn f32_points(r: &Bounds, rng: &mut ChaCha8Rng, random: usize) -> Vec<Vec<f64>> {
    let d = r.len();
    let mut points: Vec<Vec<f64>> = (0..1usize << d)
        .map(|c| {
            (0..d)
                .map(|i| if (c >> i) & 1 == 1 { r.hi[i] } else { r.lo[i] })
                .collect()
        })
        .collect();
    for _ in 0..random {
        let x: Vec<f64> = (0..d)
            .map(|i| f64::from(rng.gen_range(r.lo[i]..=r.hi[i]) as f32))
            .collect();
        if x.iter()
            .enumerate()
            .all(|(i, v)| *v >= r.lo[i] && *v <= r.hi[i])
        {
            points.push(x);
        }
    }
    points
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    // A box one f32 ulp wide on every side, and boxes of ±2¹⁰⁰ (≈ 1.3e30) and
    // ±2¹²⁷ (where the runtime's sums can overflow f32): every finite bound
    // holds the runtime's outputs at the f32 points sampled and searched;
    // a bound that cannot be finite is NaN (unknown), never a wrong number.
    #[test]
    fn extreme_boxes_hold_or_say_unknown(seed in any::<u64>(), act in 0usize..ACTIVATIONS,
                                         kind in 0usize..3, tanh_head in any::<bool>()) {
        let (d, w, a) = (3, 8, 2);
        let m = model(seed, d, w, a, act, false, tanh_head);
        let net = Net::from_model(&m);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let r = match kind {
            0 => {
                let lo: Vec<f32> = (0..d).map(|_| rng.gen_range(-2.0f32..2.0)).collect();
                Bounds {
                    lo: lo.iter().map(|v| f64::from(*v)).collect(),
                    hi: lo.iter().map(|v| f64::from(v.next_up())).collect(),
                }
            }
            1 => Bounds { lo: vec![-2f64.powi(100); d], hi: vec![2f64.powi(100); d] },
            _ => Bounds { lo: vec![-2f64.powi(127); d], hi: vec![2f64.powi(127); d] },
        };
        let mut interp = Interpreter::new(&m).unwrap();
        let points = f32_points(&r, &mut rng, 200);
        for k in 0..a {
            let mut stats = LpStats::default();
            let b = bound(&net, &r, k, &Options::default(), &mut stats);
            let methods = [Some(b.ibp), b.crown, b.lp.clone().and_then(Result::ok)];
            for mb in methods.into_iter().flatten() {
                let [lo, hi] = mb.action;
                if lo.is_nan() || hi.is_nan() {
                    continue;
                }
                prop_assert!(!mb.pre_head[0].is_nan() && !mb.pre_head[1].is_nan());
                for x in &points {
                    let (y, act_k) = run(&mut interp, x, k);
                    prop_assert!(y >= mb.pre_head[0] && y <= mb.pre_head[1], "pre-head {:?} misses {y} at {x:?}", mb.pre_head);
                    prop_assert!(act_k >= lo && act_k <= hi, "action [{lo}, {hi}] misses {act_k} at {x:?}");
                }
                let mut probe = Probe { interp: &mut interp, k, rows: None, hidden: vec![], evaluations: 0 };
                let escaped = attack::search(&mut probe, &r, lo, hi, 32, 20, seed);
                prop_assert!(escaped.is_none(), "search left [{lo}, {hi}]: {escaped:?}");
            }
        }
    }
}

/// `a = 1e-38·(2x)` is at most 3.5 in exact arithmetic for `|x| ≤ 2¹²⁷`,
/// but the runtime's `2x` overflows to ∞ there and the head clips ∞ to its
/// upper end: a certifier that ignored overflow would prove `|a| ≤ 10`.
/// Ours must not (and on a box where nothing overflows it does prove it).
#[test]
fn an_overflowing_sum_is_never_certified() {
    let mut m = model(0, 1, 2, 1, 0, false, false);
    m.layers = vec![
        Layer::Dense {
            weight: vec![vec![2.0]],
            bias: vec![0.0],
        },
        Layer::Dense {
            weight: vec![vec![1e-38]],
            bias: vec![0.0],
        },
    ];
    m.head = ActionHead::GaussianMean {
        low: vec![-f32::MAX],
        high: vec![f32::MAX],
    };
    let big = 2f64.powi(127);
    let mut interp = Interpreter::new(&m).unwrap();
    let (y, a) = run(&mut interp, &[big], 0);
    assert!(y.is_infinite() && a > 10.0, "the trap is real: {y} {a}");
    let p = Property {
        name: "overflow".into(),
        action: 0,
        low: -10.0,
        high: 10.0,
        obs_low: vec![-big],
        obs_high: vec![big],
        required: true,
    };
    for (attack, bab) in [(false, false), (false, true), (true, true)] {
        let opts = Options {
            attack,
            bab,
            max_branches: 50,
            ..Options::default()
        };
        let res = certify(&m, &p, &opts).unwrap();
        assert!(
            !matches!(res.status, Status::Certified { .. }),
            "{attack} {bab}: {:?}",
            res.status
        );
    }
    let p = Property {
        obs_low: vec![-1e30],
        obs_high: vec![1e30],
        ..p
    };
    let res = certify(&m, &p, &Options::default()).unwrap();
    assert!(
        matches!(res.status, Status::Certified { .. }),
        "{:?}",
        res.status
    );
}

/// A property that does not fit its model is a typed error naming the field, not a panic.
#[test]
fn a_mismatched_property_is_refused_before_any_work() {
    let m = model(1, 3, 8, 2, 0, false, true);
    let good = Property {
        name: "p".into(),
        action: 1,
        low: -1.0,
        high: 1.0,
        obs_low: vec![-1.0; 3],
        obs_high: vec![1.0; 3],
        required: true,
    };
    let cases = [
        (
            Property {
                action: 2,
                ..good.clone()
            },
            "action 2 does not exist (the model has 2)",
        ),
        (
            Property {
                obs_low: vec![-1.0; 2],
                ..good.clone()
            },
            "obs_low has 2 entries, expected 3",
        ),
        (
            Property {
                obs_high: vec![1.0, f64::NAN, 1.0],
                ..good.clone()
            },
            "obs_high[1] is NaN",
        ),
        (
            Property {
                low: f32::NEG_INFINITY,
                ..good.clone()
            },
            "low is -inf",
        ),
        (
            Property {
                low: 2.0,
                ..good.clone()
            },
            "limits is empty (2 > 1)",
        ),
        (
            Property {
                obs_low: vec![-1.0, 3.0, -1.0],
                ..good.clone()
            },
            "obs box [1] is empty (3 > 1)",
        ),
    ];
    for (p, want) in cases {
        let e = certify(&m, &p, &Options::default()).unwrap_err();
        assert!(e.to_string().contains(want), "{e}");
        assert!(e.to_string().contains("property \"p\""), "{e}");
    }
    assert!(certify(&m, &good, &Options::default()).is_ok());
}

#[test]
fn wide_limits_are_certified_by_some_method() {
    let mut m = model(3, 3, 8, 1, 2, true, false);
    // A head that does not clip, so the limits are proved by the bounds, not by the head.
    m.head = ActionHead::GaussianMean {
        low: vec![-1e6],
        high: vec![1e6],
    };
    let p = Property {
        name: "wide".into(),
        action: 0,
        low: -2.0,
        high: 2.0,
        obs_low: vec![-1.0; 3],
        obs_high: vec![1.0; 3],
        required: true,
    };
    let res = certify(&m, &p, &Options::default()).unwrap();
    assert!(
        matches!(res.status, Status::Certified { .. }),
        "{:?}",
        res.status
    );
}

/// A continuous GRU policy `d → 6 (tanh) → GRU 5 → a`.
fn gru_model(seed: u64, d: usize, a: usize) -> Model {
    let mut m = model(seed, d, 6, a, 2, false, true);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 5);
    let mut mat = |r: usize, c: usize| -> Vec<Vec<f32>> {
        (0..r)
            .map(|_| (0..c).map(|_| rng.gen_range(-0.8f32..0.8)).collect())
            .collect()
    };
    let (w_ih, w_hh) = (mat(15, 6), mat(15, 5));
    let b = mat(2, 15);
    let out = mat(a, 5);
    m.layers = vec![
        m.layers[0].clone(),
        Layer::Tanh,
        Layer::Gru {
            weight_ih: w_ih,
            weight_hh: w_hh,
            bias_ih: b[0].clone(),
            bias_hh: b[1].clone(),
        },
        Layer::Dense {
            weight: out,
            bias: vec![0.1; a],
        },
    ];
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    // One step over every hidden state in [−1, 1]^H: samples of (obs, h) stay inside.
    #[test]
    fn gru_one_step_bounds_hold(seed in any::<u64>(), width in 0.0f64..2.0) {
        let (d, a) = (3, 2);
        let m = gru_model(seed, d, a);
        let net = Net::from_model(&m);
        prop_assert!(net.recurrent());
        let r = region(seed, d, width);
        let mut interp = Interpreter::new(&m).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for k in 0..a {
            let mut stats = LpStats::default();
            let b = bound(&net, &r, k, &Options::default(), &mut stats);
            for _ in 0..200 {
                let obs: Vec<f32> = (0..d).map(|i| rng.gen_range(r.lo[i]..=r.hi[i]) as f32).collect();
                interp.reset();
                for h in interp.state_mut()[0].iter_mut() {
                    *h = rng.gen_range(-1.0f32..=1.0);
                }
                let act_k = interp.act(&obs).unwrap().to_vec()[k];
                for mb in [Some(b.ibp), b.crown, b.lp.clone().and_then(Result::ok)].into_iter().flatten() {
                    prop_assert!(act_k >= mb.action[0] && act_k <= mb.action[1], "{:?} misses {act_k}", mb.action);
                }
            }
        }
    }
}

#[test]
fn gru_counterexample_carries_its_hidden_state() {
    let m = gru_model(11, 3, 1);
    let p = Property {
        name: "tight".into(),
        action: 0,
        low: -0.01,
        high: 0.01,
        obs_low: vec![-1.0; 3],
        obs_high: vec![1.0; 3],
        required: true,
    };
    let res = certify(&m, &p, &Options::default()).unwrap();
    let Status::Violated { counterexample } = res.status else {
        panic!("{:?}", res.status)
    };
    assert_eq!(counterexample.hidden.len(), 1);
    assert_eq!(counterexample.hidden[0].len(), 5);
    let mut interp = Interpreter::new(&m).unwrap();
    interp.state_mut()[0].copy_from_slice(&counterexample.hidden[0]);
    let a = interp.act(&counterexample.obs).unwrap().to_vec()[0];
    assert_eq!(a.to_bits(), counterexample.action.to_bits());
    assert!(!(-0.01..=0.01).contains(&a));
    assert_eq!(res.hidden_box, Some([-1.0, 1.0]));
}
