//! Sensor-noise robustness: for every observation `o` in a box and every reading `o'` with `|o'ᵢ − oᵢ| ≤ δᵢ`, each action moves by at most `ηₖ`.
//!
//! Proof: the difference `a(o') − a(o)` is propagated jointly through the
//! network ([`super::diff`]) and through the head (tanh squash, clamp or
//! identity: a slope range again, plus the head's f32 rounding for both
//! copies), for `o` in the box and `d = o' − o` in `[−δ, δ]`. Where the
//! bound over the whole box is above some `ηₖ`, branch and bound splits
//! the observation box (the difference's slopes narrow with it) until
//! every region is proved or the budget ends. Refutation: sampling and
//! projected gradient ascent on `|a(o') − a(o)|` through the interpreter;
//! a reported pair is re-run on a fresh interpreter, and its readings are
//! f32 values within `δ` of the observation exactly.
//!
//! Feed-forward and history (windowed) models with a continuous or
//! identity head; a history model's readings may each be off by `δ` in
//! every slot of the window (δ is repeated per slot).

use std::time::Instant;

use gpo_export::interp::{Action, Interpreter};
use gpo_export::model::{ActionHead, Model};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::diff::{self, Diff};
use super::ibp::{self, Bounds};
use super::net::{Act, Net, Segment, U32};
use super::round::{add_dn, add_up, mul_up};
use super::{crown, BabStats, Options, PropertyError};

/// One robustness property.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Robustness {
    /// Name for reports.
    pub name: String,
    /// Observation box (the true observation), raw units.
    pub obs_low: Vec<f64>,
    /// Observation box, raw units.
    pub obs_high: Vec<f64>,
    /// Largest sensor error per observation (raw units, ≥ 0).
    pub delta: Vec<f64>,
    /// Largest allowed change per action (action units, ≥ 0).
    pub eta: Vec<f64>,
    /// Whether a property that is not certified fails the check.
    pub required: bool,
}

/// A pair of readings that breaks the property, as the controller computes it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pair {
    /// The observation (in the box).
    #[serde(serialize_with = "super::decimal::vec")]
    pub obs: Vec<f32>,
    /// The reading, within `δ` of it.
    #[serde(serialize_with = "super::decimal::vec")]
    pub reading: Vec<f32>,
    /// The action that moves too far.
    pub action: usize,
    /// Its value at `obs` and at `reading`.
    pub values: [f32; 2],
}

/// How a robustness property came out.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum RobustStatus {
    /// Every action's change is proved within `η`.
    Certified,
    /// A pair breaks it.
    Violated {
        /// The pair.
        witness: Pair,
    },
    /// Neither, within the budget.
    Unknown {
        /// Why.
        reason: String,
    },
}

/// The outcome for one robustness property.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustResult {
    /// The property (a history model's: stacked over the window).
    pub property: Robustness,
    /// The outcome.
    pub status: RobustStatus,
    /// Per action, the proved bound on `|a(o') − a(o)|` over the whole box
    /// in one pass (NaN: none).
    pub whole_box: Vec<f64>,
    /// Per action, the proved bound after branch and bound (the largest over
    /// the proved regions; NaN where some region stayed open).
    pub bound: Vec<f64>,
    /// Per action, the largest change the search found.
    pub found: Vec<f64>,
    /// Branch and bound.
    pub bab: BabStats,
    /// Interpreter evaluations of the search.
    pub evaluations: usize,
    /// Wall time (s).
    pub seconds: f64,
}

impl RobustResult {
    /// Whether it was certified.
    pub fn certified(&self) -> bool {
        matches!(self.status, RobustStatus::Certified)
    }
}

/// Checks `r` against `model`: lengths, finite non-negative `δ` and `η`,
/// a continuous or identity head and no GRU.
pub fn check_property(r: &Robustness, model: &Model) -> Result<(), PropertyError> {
    let unsupported = |reason: &str| PropertyError::Unsupported {
        property: r.name.clone(),
        reason: reason.into(),
    };
    if matches!(model.head, ActionHead::CategoricalArgmax { .. }) {
        return Err(unsupported(
            "the model's actions are discrete (argmax): an action change η does not apply; use argmax = K on a box instead",
        ));
    }
    if Net::from_model(model)
        .segments
        .iter()
        .any(|s| matches!(s, Segment::Gru(_)))
    {
        return Err(unsupported(
            "the model has a GRU layer: robustness is certified for feed-forward and history models",
        ));
    }
    super::property::check_box(&r.name, &r.obs_low, &r.obs_high, model, "")?;
    let n_obs = r.obs_low.len();
    for (field, v, expected) in [
        ("robustness.delta", &r.delta, n_obs),
        ("robustness.eta", &r.eta, model.head.input_dim()),
    ] {
        // δ may also be given per observation for a window box.
        let ok = v.len() == expected || (field.ends_with("delta") && v.len() == model.obs_dim);
        if !ok {
            return Err(PropertyError::Length {
                property: r.name.clone(),
                field: field.into(),
                len: v.len(),
                expected,
            });
        }
        if let Some((i, x)) = v
            .iter()
            .enumerate()
            .find(|(_, x)| !(x.is_finite() && **x >= 0.0))
        {
            return Err(PropertyError::Negative {
                property: r.name.clone(),
                field: format!("{field}[{i}]"),
                value: *x,
            });
        }
    }
    Ok(())
}

/// Per action, a bound on `|a(o + d) − a(o)|` for `o` in `region` and `d`
/// in `[−δ, δ]` (NaN: no bound).
pub fn bound(net: &Net, region: &Bounds, delta: &[f64], opts: &Options) -> Vec<f64> {
    let widened = Bounds {
        lo: region
            .lo
            .iter()
            .zip(delta)
            .map(|(l, d)| add_dn(*l, -d))
            .collect(),
        hi: region
            .hi
            .iter()
            .zip(delta)
            .map(|(h, d)| add_up(*h, *d))
            .collect(),
    };
    let (mut one, mut two) = (region.clone(), widened);
    let mut d = Diff::input(delta.len());
    let boxes = |ops, cur: &Bounds| {
        let ib = ibp::propagate(ops, cur);
        if opts.crown {
            crown::crown(ops, cur, &ib).bounds
        } else {
            ib
        }
    };
    for seg in &net.segments {
        let Segment::Ops(ops) = seg else {
            return vec![f64::NAN; net.head.input_dim()];
        };
        let b2 = boxes(ops, &two);
        // A point is inside the widened box: its copy's boxes may be taken
        // from there (every bound used grows with its box), one pass saved.
        let point = one.lo == one.hi;
        let b1 = if point { b2.clone() } else { boxes(ops, &one) };
        d = diff::propagate(ops, d, delta, &b1, &b2);
        one = b1.last().cloned().unwrap_or(one);
        two = b2.last().cloned().unwrap_or(two);
    }
    head(&net.head, &d, delta, &one, &two)
}

/// The head's change per action, from the pre-head difference `d` and
/// each copy's pre-head box.
fn head(head: &ActionHead, d: &Diff, delta: &[f64], one: &Bounds, two: &Bounds) -> Vec<f64> {
    match head {
        ActionHead::Identity { .. } | ActionHead::CategoricalArgmax { .. } => d.magnitude(delta),
        ActionHead::TanhGaussianMean { low, high } => {
            let out1 = ibp::activation(Act::Tanh, one);
            let out2 = ibp::activation(Act::Tanh, two);
            let t = diff::activation(Act::Tanh, d, delta, (one, two), (&out1, &out2));
            t.magnitude(delta)
                .iter()
                .enumerate()
                .map(|(k, m)| {
                    let (l, h) = (f64::from(low[k]), f64::from(high[k]));
                    let half_span = mul_up(0.5, add_up(h, -l));
                    // `low + span·0.5·(t + 1)` in f32 for each copy (see `query::head_slack`).
                    let slack = 2.0 * 8.0 * U32 * 2.0 * l.abs().max(h.abs());
                    add_up(mul_up(half_span, *m), slack)
                })
                .collect()
        }
        ActionHead::GaussianMean { low, high } => d
            .magnitude(delta)
            .iter()
            .enumerate()
            .map(|(k, m)| {
                // clamp is 1-Lipschitz and exact in f32; both copies pinned to
                // the same limit do not move at all.
                let (l, h) = (f64::from(low[k]), f64::from(high[k]));
                let (a, b) = (one.lo[k].min(two.lo[k]), one.hi[k].max(two.hi[k]));
                if a >= h || b <= l {
                    0.0
                } else {
                    *m
                }
            })
            .collect(),
    }
}

/// Evaluates every action of a fresh run of the interpreter at `obs`.
fn actions(interp: &mut Interpreter, obs: &[f32]) -> Option<Vec<f32>> {
    interp.reset();
    match interp.act(obs).ok()? {
        Action::Continuous(v) => Some(v),
        Action::Discrete(_) => None,
    }
}

/// Whether `|r − o| ≤ δ` exactly. The f64 difference of two f32 values
/// is exact when their exponents are within 29 of each other or either is
/// zero; otherwise its next f64 up bounds the exact one.
fn within(o: f32, r: f32, delta: f64) -> bool {
    let s = (f64::from(r) - f64::from(o)).abs();
    let exponent = |x: f32| i32::try_from((x.to_bits() >> 23) & 0xff).unwrap_or(0);
    let exact = o == 0.0 || r == 0.0 || (exponent(o) - exponent(r)).abs() <= 28;
    if exact {
        s <= delta
    } else {
        super::round::up(s) <= delta
    }
}

/// The f32 reading nearest `o + d` within `δ` of `o` (`o` itself if none).
fn reading(o: f32, d: f64, delta: f64) -> f32 {
    let x = f64::from(o) + d.clamp(-delta, delta);
    let mut r = x as f32;
    for _ in 0..4 {
        if within(o, r, delta) {
            return r;
        }
        r = f32_towards(r, f64::from(o));
    }
    o
}

/// The next f32 from `x` towards `to`.
fn f32_towards(x: f32, to: f64) -> f32 {
    super::f32_step(x, to > f64::from(x))
}

/// The f32 value nearest `x` inside `[lo, hi]` (if there is one).
fn snap(x: f64, lo: f64, hi: f64) -> f32 {
    let mut f = x.clamp(lo, hi) as f32;
    if f64::from(f) < lo {
        f = f32_towards(f, f64::INFINITY);
    }
    if f64::from(f) > hi {
        f = f32_towards(f, f64::NEG_INFINITY);
    }
    f
}

/// The search's state: the interpreter and what it found.
struct Search<'a> {
    interp: &'a mut Interpreter,
    p: &'a Robustness,
    evaluations: usize,
    /// Per action, the largest change seen and its pair.
    best: Vec<(f64, Option<Pair>)>,
}

impl Search<'_> {
    /// The pair for `x = (o, d)`, its changes recorded; the change of every
    /// action (NaN where the interpreter gave none).
    fn eval(&mut self, x: &[f64]) -> Vec<f64> {
        let n = self.p.obs_low.len();
        let obs: Vec<f32> = (0..n)
            .map(|i| snap(x[i], self.p.obs_low[i], self.p.obs_high[i]))
            .collect();
        let read: Vec<f32> = (0..n)
            .map(|i| reading(obs[i], x[n + i], self.p.delta[i]))
            .collect();
        self.evaluations += 2;
        let mut changes = vec![f64::NAN; self.best.len()];
        let (Some(a), Some(b)) = (actions(self.interp, &obs), actions(self.interp, &read)) else {
            return changes;
        };
        for (j, (u, v)) in a.iter().zip(&b).enumerate() {
            let c = (f64::from(*v) - f64::from(*u)).abs();
            if let Some(slot) = changes.get_mut(j) {
                *slot = c;
            }
            if let Some(best) = self.best.get_mut(j) {
                if c > best.0 {
                    *best = (
                        c,
                        Some(Pair {
                            obs: obs.clone(),
                            reading: read.clone(),
                            action: j,
                            values: [*u, *v],
                        }),
                    );
                }
            }
        }
        changes
    }

    /// Samples then projected gradient ascent per action.
    fn run(&mut self, samples: usize, steps: usize, seed: u64) {
        let n = self.p.obs_low.len();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let lo: Vec<f64> = self
            .p
            .obs_low
            .iter()
            .copied()
            .chain(self.p.delta.iter().map(|d| -d))
            .collect();
        let hi: Vec<f64> = self
            .p
            .obs_high
            .iter()
            .copied()
            .chain(self.p.delta.iter().copied())
            .collect();
        let mut starts = Vec::with_capacity(samples);
        for s in 0..samples {
            let x: Vec<f64> = (0..2 * n)
                .map(|i| {
                    // Half the readings at a corner of the δ box, where the
                    // largest changes usually are.
                    if i >= n && s % 2 == 0 {
                        if rng.gen_bool(0.5) {
                            hi[i]
                        } else {
                            lo[i]
                        }
                    } else {
                        rng.gen_range(lo[i]..=hi[i])
                    }
                })
                .collect();
            let c = self.eval(&x);
            starts.push((c, x));
        }
        for k in 0..self.best.len() {
            // Each start's changes were recorded when it was sampled.
            let mut scored: Vec<(f64, Vec<f64>)> = starts
                .iter()
                .map(|(c, x)| (c.get(k).copied().unwrap_or(f64::NAN), x.clone()))
                .collect();
            scored.sort_by(|a, b| b.0.total_cmp(&a.0));
            for (_, start) in scored.into_iter().take(4) {
                let mut x = start;
                let mut step: Vec<f64> = (0..2 * n).map(|i| 0.05 * (hi[i] - lo[i])).collect();
                let mut cur = self.eval(&x).get(k).copied().unwrap_or(f64::NAN);
                for _ in 0..steps {
                    let mut moved = false;
                    for i in 0..2 * n {
                        if step[i] <= 0.0 {
                            continue;
                        }
                        for dir in [1.0, -1.0] {
                            let mut y = x.clone();
                            y[i] = (y[i] + dir * step[i]).clamp(lo[i], hi[i]);
                            let c = self.eval(&y).get(k).copied().unwrap_or(f64::NAN);
                            if c > cur {
                                (x, cur, moved) = (y, c, true);
                                break;
                            }
                        }
                    }
                    if !moved {
                        step.iter_mut().for_each(|s| *s *= 0.5);
                    }
                }
            }
        }
    }
}

/// Confirms a pair on a fresh interpreter: inside the box, within `δ`, and
/// the action moves by more than `η`.
fn confirm(model: &Model, p: &Robustness, w: &Pair) -> bool {
    let n = p.obs_low.len();
    let inside = (0..n).all(|i| {
        let o = f64::from(w.obs[i]);
        o >= p.obs_low[i] && o <= p.obs_high[i] && within(w.obs[i], w.reading[i], p.delta[i])
    });
    let Ok(mut interp) = Interpreter::new(model) else {
        return false;
    };
    let (Some(a), Some(b)) = (
        actions(&mut interp, &w.obs),
        actions(&mut interp, &w.reading),
    ) else {
        return false;
    };
    let k = w.action;
    inside
        && a.get(k).zip(b.get(k)).is_some_and(|(u, v)| {
            // Two f32 actions: their f64 difference is exact unless their
            // exponents are far apart, and then rounding it down stays below.
            let c = (f64::from(*v) - f64::from(*u)).abs();
            [*u, *v] == w.values && super::round::dn(c) > p.eta[k]
        })
}

/// Certifies or refutes `r` on `model` within `opts`' budgets.
pub fn check(model: &Model, r: &Robustness, opts: &Options) -> crate::Result<RobustResult> {
    model.validate()?;
    check_property(r, model)?;
    if let Some(k) = model.history {
        let per_slot = |v: &[f64], len: usize| {
            if v.len() == k * len {
                v.to_vec()
            } else {
                v.repeat(k)
            }
        };
        let d = model.obs_dim;
        let stacked = Robustness {
            obs_low: per_slot(&r.obs_low, d),
            obs_high: per_slot(&r.obs_high, d),
            delta: per_slot(&r.delta, d),
            ..r.clone()
        };
        return check(&model.windowed(), &stacked, opts);
    }
    let start = Instant::now();
    let net = Net::from_model(model);
    let n_act = model.head.input_dim();
    let mut interp = Interpreter::new(model)?;
    let mut search = Search {
        interp: &mut interp,
        p: r,
        evaluations: 0,
        best: vec![(0.0, None); n_act],
    };
    if opts.attack {
        search.run(256, 30, opts.seed);
    }
    let found: Vec<f64> = search.best.iter().map(|b| b.0).collect();
    let evaluations = search.evaluations;
    let witness = search
        .best
        .iter()
        .enumerate()
        .filter(|(k, b)| b.0 > r.eta[*k])
        .find_map(|(_, b)| b.1.clone().filter(|w| confirm(model, r, w)));
    let region = Bounds {
        lo: r.obs_low.clone(),
        hi: r.obs_high.clone(),
    };
    let whole_box = bound(&net, &region, &r.delta, opts);
    let finish = |status, bound, bab| RobustResult {
        property: r.clone(),
        status,
        whole_box: whole_box.clone(),
        bound,
        found: found.clone(),
        bab,
        evaluations,
        seconds: start.elapsed().as_secs_f64(),
    };
    if let Some(w) = witness {
        return Ok(finish(
            RobustStatus::Violated { witness: w },
            vec![f64::NAN; n_act],
            BabStats::default(),
        ));
    }
    let proved = |b: &[f64]| b.iter().zip(&r.eta).all(|(b, e)| *b <= *e);
    if proved(&whole_box) {
        let b = whole_box.clone();
        return Ok(finish(RobustStatus::Certified, b, BabStats::default()));
    }
    let mut stats = BabStats::default();
    if !opts.bab {
        let reason = format!(
            "the whole-box bound {whole_box:?} is not within η = {:?} and branch and bound is off",
            r.eta
        );
        return Ok(finish(
            RobustStatus::Unknown { reason },
            vec![f64::NAN; n_act],
            stats,
        ));
    }
    let widths: Vec<f64> = region
        .lo
        .iter()
        .zip(&region.hi)
        .map(|(l, h)| h - l)
        .collect();
    let mut worst = vec![0.0f64; n_act];
    let mut stack = vec![(region, 0usize)];
    while let Some((b, depth)) = stack.pop() {
        if stats.branches >= opts.max_branches || start.elapsed().as_secs_f64() > opts.time_limit_s
        {
            stats.open = stack.len() + 1;
            let reason = format!(
                "budget reached ({} branches, {:.1} s) with {} regions open",
                stats.branches,
                start.elapsed().as_secs_f64(),
                stats.open
            );
            return Ok(finish(
                RobustStatus::Unknown { reason },
                vec![f64::NAN; n_act],
                stats,
            ));
        }
        stats.branches += 1;
        stats.depth = stats.depth.max(depth);
        let here = bound(&net, &b, &r.delta, opts);
        if proved(&here) {
            stats.certified += 1;
            for (w, h) in worst.iter_mut().zip(&here) {
                *w = w.max(*h);
            }
            continue;
        }
        // Split the widest side, relative to the box's.
        let Some(i) = (0..b.len()).filter(|i| widths[*i] > 0.0).max_by(|x, y| {
            ((b.hi[*x] - b.lo[*x]) / widths[*x]).total_cmp(&((b.hi[*y] - b.lo[*y]) / widths[*y]))
        }) else {
            stats.open = stack.len() + 1;
            let reason =
                "a region of zero width is not proved: the bound itself is above η".to_string();
            return Ok(finish(
                RobustStatus::Unknown { reason },
                vec![f64::NAN; n_act],
                stats,
            ));
        };
        let (lo, hi) = b.split(i);
        stack.push((lo, depth + 1));
        stack.push((hi, depth + 1));
    }
    Ok(finish(RobustStatus::Certified, worst, stats))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use gpo_export::model::Model;
    use proptest::prelude::*;
    use rand::Rng;

    /// A 3-input MLP of widths 6, 5 and 2 outputs with weights in ±1 and
    /// a normaliser in front.
    fn model(act: &str, head: ActionHead, seed: u64) -> Model {
        use gpo_export::network::Layer;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut dense = |i: usize, o: usize| Layer::Dense {
            weight: (0..o)
                .map(|_| (0..i).map(|_| rng.gen_range(-1.0f32..1.0)).collect())
                .collect(),
            bias: (0..o).map(|_| rng.gen_range(-0.5f32..0.5)).collect(),
        };
        let f = || match act {
            "tanh" => Layer::Tanh,
            "relu" => Layer::Relu,
            "silu" => Layer::Silu,
            _ => Layer::Sigmoid,
        };
        let layers = vec![
            Layer::Normalize {
                mean: vec![0.1, -0.2, 0.0],
                inv_std: vec![2.0, 1.5, 0.5],
                clip: Some(3.0),
            },
            dense(3, 6),
            f(),
            dense(6, 5),
            f(),
            dense(5, 2),
        ];
        let provenance = crate::bounds::test_provenance();
        Model::new(provenance, 3, layers, head)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

        /// The proved bound is never below a change the interpreter really makes.
        #[test]
        fn no_sampled_pair_moves_an_action_past_the_bound(
            seed in 0u64..1000, a in 0usize..4, h in 0usize..3,
            width in 0.01f64..2.0, delta in 0.0f64..0.5,
        ) {
            let act = ["tanh", "relu", "silu", "sigmoid"][a];
            let head = match h {
                0 => ActionHead::Identity { outputs: 2 },
                1 => ActionHead::TanhGaussianMean { low: vec![-2.0, -1.0], high: vec![2.0, 0.5] },
                _ => ActionHead::GaussianMean { low: vec![-0.3, -1.0], high: vec![0.3, 1.0] },
            };
            let m = model(act, head, seed);
            let net = Net::from_model(&m);
            let region = Bounds { lo: vec![-width, 0.0, -0.5 * width], hi: vec![width, 2.0 * width, 0.1] };
            let d = vec![delta, 0.5 * delta, delta];
            let b = bound(&net, &region, &d, &Options::default());
            let mut interp = Interpreter::new(&m).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for _ in 0..200 {
                let o: Vec<f32> = (0..3).map(|i| snap(rng.gen_range(region.lo[i]..=region.hi[i]), region.lo[i], region.hi[i])).collect();
                let r: Vec<f32> = (0..3).map(|i| {
                    let x = if rng.gen_bool(0.5) { d[i] } else { rng.gen_range(-d[i]..=d[i]) };
                    reading(o[i], if rng.gen_bool(0.5) { x } else { -x }, d[i])
                }).collect();
                let a0 = actions(&mut interp, &o).unwrap();
                let a1 = actions(&mut interp, &r).unwrap();
                for k in 0..2 {
                    let c = (f64::from(a1[k]) - f64::from(a0[k])).abs();
                    prop_assert!(b[k].is_finite() && c <= b[k], "action {k}: change {c} at {o:?} → {r:?} above the bound {}", b[k]);
                }
            }
        }
    }

    #[test]
    fn readings_stay_within_delta_exactly() {
        for (o, d, delta) in [
            (1.0f32, 0.1, 0.1),
            (-3.5, -0.25, 0.25),
            (1e-8, 1e-9, 1e-9),
            (0.0, 5.0, 0.0),
            (1e20, -1e-20, 1e-20),
        ] {
            let r = reading(o, d, delta);
            assert!(within(o, r, delta), "{o} {d} {delta}: {r}");
            assert!(
                (f64::from(r) - f64::from(o)).abs() <= delta,
                "{o} {d} {delta}: {r}"
            );
        }
        assert!(!within(1.0, 1.1, 0.1));
    }

    #[test]
    fn tanh_slopes_bracket_the_derivative() {
        let (lo, hi) = diff::slope_range(Act::Tanh, -0.5, 2.0).unwrap();
        assert!(lo <= 1.0 - 2.0f64.tanh().powi(2) && hi >= 1.0);
    }
}
