//! How far an int8 controller's actions can be from its float model's: a certified `ε` per action over an observation box, and the largest difference a search finds.
//!
//! The int8 controller is exact integer arithmetic after its input
//! quantisation `qᵢ = round_to_i8(xᵢ·aᵢ + cᵢ)`, so it is constant on each
//! *cell* of observations with the same input codes, and over a region it
//! can be bounded exactly by integer interval arithmetic: every stage is
//! monotone in its input (the dense sum by the weights' signs; the
//! requantisation, being roundings of a product by a non-negative
//! multiplier; saturation) except the tables, whose range over an interval
//! of codes is read off directly. The float controller is bounded over the
//! same region by the methods of [`super`] (sound for its f32 arithmetic,
//! head included). A region's bound on `|a_q − a_f|` is the smaller of
//! `max(hi_q − lo_f, hi_f − lo_q)` and the joint bound of [`super::qdiff`],
//! which carries the difference itself through the layers (an affine form
//! in the roundings), so it shrinks with the quantisation error instead of
//! staying at the width of the action's range.
//!
//! Branch and bound splits the region with the largest bound relative to
//! the largest difference found so far, at the boundary between two input
//! codes (found by bisection over f32 values, the observations the
//! controller can read), so the leaves become cells, on which the int8
//! side is one known value and the bound is the float side's range around
//! it. The certified `ε` is the largest bound over all leaves, wherever
//! the budget stops the search: it is sound at any point, and tight once
//! the leaves are cells. The difference is measured at every region's
//! centre on both interpreters, so the search's largest difference is a
//! real pair of actions.

use std::collections::BinaryHeap;
use std::time::Instant;

use gpo_export::interp::{Action, Interpreter};
use gpo_export::model::Model;
use gpo_export::qinterp::QInterpreter;
use gpo_export::qmodel::{QHead, QLayer, QModel};
use gpo_runtime::quant::{quantize_input, requantize, saturate_i8};
use rayon::prelude::*;
use serde::Serialize;

use super::ibp::Bounds;
use super::lp::LpStats;
use super::net::{Net, Segment};
use super::{relax_net, Options, PropertyError};

/// A spec's `epsilon` property: the int8 controller's actions stay within
/// `ε` of the float model's over a box.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuantProperty {
    /// Name for reports.
    pub name: String,
    /// Observation box, raw units.
    pub obs_low: Vec<f64>,
    /// Observation box, raw units.
    pub obs_high: Vec<f64>,
    /// Per action, the largest allowed `|a_q − a_f|`.
    pub epsilon: Vec<f64>,
    /// Whether a property that is not certified fails the check.
    pub required: bool,
}

/// How an `epsilon` property came out.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum QuantStatus {
    /// `|a_q − a_f| ≤ ε` proved for every action.
    Certified,
    /// An observation where an action differs by more than its `ε`.
    Violated {
        /// The observation.
        #[serde(serialize_with = "super::decimal::vec")]
        obs: Vec<f32>,
        /// The action.
        action: usize,
        /// The float and the int8 controller's values there.
        values: [f32; 2],
    },
    /// Neither within the budget.
    Unknown {
        /// Why.
        reason: String,
    },
}

/// The outcome of an `epsilon` property.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuantResult {
    /// The property.
    pub property: QuantProperty,
    /// The outcome.
    pub status: QuantStatus,
    /// The bounds and the search behind it.
    pub bounds: Epsilon,
}

impl QuantResult {
    /// Whether it was certified.
    pub fn certified(&self) -> bool {
        matches!(self.status, QuantStatus::Certified)
    }
}

/// Proves or refutes `p` for the float `model` and its int8 `q`.
pub fn check(
    model: &Model,
    q: &QModel,
    p: &QuantProperty,
    opts: &Options,
) -> crate::Result<QuantResult> {
    check_pair(&p.name, model, q, &p.obs_low, &p.obs_high)?;
    let e = epsilon(
        model,
        q,
        &p.obs_low,
        &p.obs_high,
        &Goal::Within(p.epsilon.clone()),
        opts,
    )?;
    let broken = e.found.iter().zip(&p.epsilon).position(|(f, eps)| f > eps);
    let status = if let Some(k) = broken {
        // Re-run on fresh interpreters: the pair the certificate reports (a
        // history pair's witness is a whole window: the pair over it).
        let obs = e.at[k].clone();
        let mut fi = Interpreter::new(&model.windowed())?;
        let mut qi = QInterpreter::new(&q.windowed())?;
        let (Action::Continuous(a), Action::Continuous(b)) = (fi.act(&obs)?, qi.act(&obs)?) else {
            return Err(PropertyError::Unsupported {
                property: p.name.clone(),
                reason: "a discrete action has no ε".into(),
            }
            .into());
        };
        QuantStatus::Violated {
            obs,
            action: k,
            values: [a[k], b[k]],
        }
    } else if e.epsilon.iter().zip(&p.epsilon).all(|(b, eps)| b <= eps) {
        QuantStatus::Certified
    } else {
        QuantStatus::Unknown {
            reason: format!(
                "the bound {:?} is not within ε = {:?} when the budget ended ({} regions, {:.1} s); the largest difference found is {:?}",
                e.epsilon, p.epsilon, e.regions, e.seconds, e.found
            ),
        }
    };
    Ok(QuantResult {
        property: p.clone(),
        status,
        bounds: e,
    })
}

/// When the search may stop.
#[derive(Debug, Clone, PartialEq)]
pub enum Goal {
    /// Every action's bound within this multiple of the largest difference found.
    Ratio(f64),
    /// Every action's bound within these `ε` (one per action): a proof of
    /// `|a_q − a_f| ≤ ε`; the search also stops when a measured difference
    /// exceeds an `ε` (a refutation).
    Within(Vec<f64>),
}

/// The outcome of bounding `|a_q − a_f|` over a box.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Epsilon {
    /// Per action, the certified bound on `|a_q(o) − a_f(o)|` over every
    /// f32 observation of the box (NaN: none).
    pub epsilon: Vec<f64>,
    /// Per action, the largest difference measured.
    pub found: Vec<f64>,
    /// Per action, the observation where it was measured.
    #[serde(serialize_with = "super::decimal::nested")]
    pub at: Vec<Vec<f32>>,
    /// Regions bounded.
    pub regions: usize,
    /// Leaves that are single cells (one int8 input code per entry).
    pub cells: usize,
    /// Leaves still wider than a cell when the search stopped.
    pub open: usize,
    /// Whether the search stopped on its [`Goal`] rather than its budget.
    pub reached_target: bool,
    /// Wall time (s).
    pub seconds: f64,
}

/// Checks that `q` can be compared with `model` over the box `[low, high]`:
/// same observation and action lengths, a continuous int8 head, a
/// feed-forward float model, and a box inside the int8 input's calibrated
/// range (outside it the inputs saturate and the int8 controller no longer
/// stands for the float one).
pub fn check_pair(
    name: &str,
    model: &Model,
    q: &QModel,
    low: &[f64],
    high: &[f64],
) -> Result<(), PropertyError> {
    let unsupported = |reason: String| PropertyError::Unsupported {
        property: name.into(),
        reason,
    };
    q.validate()
        .map_err(|e| unsupported(format!("the quantised model is invalid: {e}")))?;
    if q.obs_dim != model.obs_dim {
        return Err(unsupported(format!(
            "the quantised model reads {} observations, the float model {}",
            q.obs_dim, model.obs_dim
        )));
    }
    let QHead::Tables { tables, .. } = &q.head else {
        return Err(unsupported(
            "the quantised model's head is argmax: the action difference applies to continuous heads".into(),
        ));
    };
    if tables.len() != model.head.input_dim() {
        return Err(unsupported(format!(
            "the quantised model has {} actions, the float model {}",
            tables.len(),
            model.head.input_dim()
        )));
    }
    if model.history != q.history {
        return Err(unsupported(format!(
            "the float model's window holds {} observations, the quantised model's {}",
            model.window(),
            q.window()
        )));
    }
    if Net::from_model(model)
        .segments
        .iter()
        .any(|s| matches!(s, Segment::Gru(_)))
    {
        return Err(unsupported(
            "the float model is recurrent: int8 export is for feed-forward controllers".into(),
        ));
    }
    super::property::check_box(name, low, high, model, "")?;
    let (low, high) = (window_box(model, low), window_box(model, high));
    for i in 0..q.input_dim() {
        let (a, c) = (f64::from(q.input.a[i]), f64::from(q.input.c[i]));
        // round_to_i8 saturates past ±127.5: the calibrated range ends there.
        let ends = [low[i] * a + c, high[i] * a + c];
        if ends.iter().any(|v| v.is_nan() || v.abs() >= 127.5) {
            let (x0, x1) = ((-127.5 - c) / a, (127.5 - c) / a);
            return Err(PropertyError::Outside {
                property: name.into(),
                field: format!("obs box [{i}]"),
                low: low[i],
                high: high[i],
                range_low: x0.min(x1),
                range_high: x0.max(x1),
            });
        }
    }
    Ok(())
}

/// A side of a box for `model`'s layers: a history model's per-step side
/// (`obs_dim` entries) repeated over its window, oldest slot first (as
/// [`super::stacked`] does); a window side or a memoryless model's as it is.
fn window_box(model: &Model, side: &[f64]) -> Vec<f64> {
    match model.history {
        Some(k) if side.len() == model.obs_dim => side.repeat(k),
        _ => side.to_vec(),
    }
}

/// The smallest box holding every observation (`n` entries each; `±∞`
/// sides if there are none), e.g. a log's or a calibration's.
pub fn observed_box<'a>(
    obs: impl IntoIterator<Item = &'a [f32]>,
    n: usize,
) -> (Vec<f64>, Vec<f64>) {
    let mut low = vec![f64::INFINITY; n];
    let mut high = vec![f64::NEG_INFINITY; n];
    for o in obs {
        for (i, v) in o.iter().enumerate().take(n) {
            low[i] = low[i].min(f64::from(*v));
            high[i] = high[i].max(f64::from(*v));
        }
    }
    (low, high)
}

/// Regions of at most this many cells (input code combinations) get the
/// separate bound only.
const JOINT_MIN_CELLS: f64 = 64.0;

/// The int8 input code of `x` for entry `i`.
fn code(q: &QModel, i: usize, x: f32) -> i8 {
    quantize_input(x, q.input.a[i], q.input.c[i])
}

/// The smallest f32 `≥ x` and the largest `≤ y`.
fn f32_inside(x: f64, y: f64) -> (f32, f32) {
    let (up, down) = (|v| super::f32_step(v, true), |v| super::f32_step(v, false));
    let mut a = x as f32;
    if f64::from(a) < x {
        a = up(a);
    }
    let mut b = y as f32;
    if f64::from(b) > y {
        b = down(b);
    }
    (a, b)
}

/// Per action, the int8 controller's action range over the input codes
/// `[lo, hi]` (inclusive, per entry): exact integer interval arithmetic.
fn int8_range(q: &QModel, lo: &[i8], hi: &[i8]) -> Vec<[f32; 2]> {
    let (mut l, mut h): (Vec<i32>, Vec<i32>) = (
        lo.iter().map(|v| i32::from(*v)).collect(),
        hi.iter().map(|v| i32::from(*v)).collect(),
    );
    for layer in &q.layers {
        match layer {
            QLayer::Dense {
                weight,
                bias,
                multiplier,
                shift,
                ..
            } => {
                let mut nl = Vec::with_capacity(bias.len());
                let mut nh = Vec::with_capacity(bias.len());
                for (o, row) in weight.iter().enumerate() {
                    // The validated accumulator bound keeps these in i32.
                    let (mut a, mut b) = (i64::from(bias[o]), i64::from(bias[o]));
                    for (w, (x0, x1)) in row.iter().zip(l.iter().zip(&h)) {
                        let w = i64::from(*w);
                        let (p, r) = (w * i64::from(*x0), w * i64::from(*x1));
                        a += p.min(r);
                        b += p.max(r);
                    }
                    let sat = |v: i64| {
                        let v = v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
                        i32::from(saturate_i8(requantize(v, multiplier[o], shift[o])))
                    };
                    nl.push(sat(a));
                    nh.push(sat(b));
                }
                (l, h) = (nl, nh);
            }
            QLayer::Table { table, .. } => {
                for (x0, x1) in l.iter_mut().zip(h.iter_mut()) {
                    let part = &table[(*x0 + 128) as usize..=(*x1 + 128) as usize];
                    let mn = part.iter().copied().min().map_or(0, i32::from);
                    let mx = part.iter().copied().max().map_or(0, i32::from);
                    (*x0, *x1) = (mn, mx);
                }
            }
        }
    }
    match &q.head {
        QHead::Tables { tables, .. } => tables
            .iter()
            .zip(l.iter().zip(&h))
            .map(|(t, (x0, x1))| {
                let part = &t[(*x0 + 128) as usize..=(*x1 + 128) as usize];
                let mn = part.iter().copied().fold(f32::INFINITY, f32::min);
                let mx = part.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                [mn, mx]
            })
            .collect(),
        QHead::Argmax { .. } => Vec::new(),
    }
}

/// A region of the box and its bounds.
struct Region {
    /// f32 ends, inclusive.
    lo: Vec<f32>,
    hi: Vec<f32>,
    /// Per action, the bound on `|a_q − a_f|` here.
    bound: Vec<f64>,
    /// One input code per entry.
    cell: bool,
    /// `max_k bound_k / found_k` when it was bounded (an upper bound of
    /// its current value: `found` only grows).
    score: f64,
}

impl PartialEq for Region {
    fn eq(&self, other: &Self) -> bool {
        self.score.total_cmp(&other.score).is_eq()
    }
}
impl Eq for Region {}
impl PartialOrd for Region {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Region {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.score.total_cmp(&other.score)
    }
}

/// The search: both interpreters, the float network and what was found.
/// Cloned per worker thread: the interpreters are reset before every use.
#[derive(Clone)]
struct Search<'a> {
    q: &'a QModel,
    goal: Goal,
    net: Net,
    opts: Options,
    float: Interpreter,
    int8: QInterpreter,
    /// The joint difference bound ([`super::qdiff`]), where the pair's shape allows it.
    joint: Option<super::qdiff::Joint>,
    found: Vec<f64>,
    at: Vec<Vec<f32>>,
    regions: usize,
}

impl Search<'_> {
    /// How far a region's bound is from the goal: `≤ 1` is done.
    fn score(&self, bound: &[f64]) -> f64 {
        bound
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let denom = match &self.goal {
                    Goal::Ratio(r) => r * self.found[k],
                    Goal::Within(eps) => eps[k],
                };
                if b.is_nan() {
                    f64::INFINITY
                } else {
                    b / denom.max(1e-30)
                }
            })
            .fold(0.0, f64::max)
    }

    /// Whether a measured difference already exceeds its `ε`.
    fn refuted(&self) -> bool {
        match &self.goal {
            Goal::Ratio(_) => false,
            Goal::Within(eps) => self.found.iter().zip(eps).any(|(f, e)| f > e),
        }
    }

    /// Measures the difference at `obs`.
    fn measure(&mut self, obs: &[f32]) {
        self.float.reset();
        let (Ok(Action::Continuous(f)), Ok(Action::Continuous(q))) =
            (self.float.act(obs), self.int8.act(obs))
        else {
            return;
        };
        for (k, (a, b)) in f.iter().zip(&q).enumerate() {
            let d = (f64::from(*b) - f64::from(*a)).abs();
            if d > self.found[k] {
                self.found[k] = d;
                self.at[k] = obs.to_vec();
            }
        }
    }

    /// Bounds a region and measures at its centre.
    fn region(&mut self, lo: Vec<f32>, hi: Vec<f32>) -> Region {
        self.regions += 1;
        let n = lo.len();
        let centre: Vec<f32> = (0..n)
            .map(|i| {
                f32_inside(
                    0.5 * f64::from(lo[i]) + 0.5 * f64::from(hi[i]),
                    f64::from(hi[i]),
                )
                .0
            })
            .collect();
        self.measure(&centre);
        let codes: Vec<[i8; 2]> = (0..n)
            .map(|i| {
                let (a, b) = (code(self.q, i, lo[i]), code(self.q, i, hi[i]));
                [a.min(b), a.max(b)]
            })
            .collect();
        let cell = codes.iter().all(|c| c[0] == c[1]);
        if cell {
            // The int8 action is one value here; the float one is extreme at
            // the cell's edges more often than at its centre.
            for corner in 0..(1usize << n.min(6)) {
                let x: Vec<f32> = (0..n)
                    .map(|i| {
                        if i < 6 && (corner >> i) & 1 == 1 {
                            hi[i]
                        } else {
                            lo[i]
                        }
                    })
                    .collect();
                self.measure(&x);
            }
        }
        let lq: Vec<i8> = codes.iter().map(|c| c[0]).collect();
        let hq: Vec<i8> = codes.iter().map(|c| c[1]).collect();
        let int8 = int8_range(self.q, &lq, &hq);
        let region = Bounds {
            lo: lo.iter().map(|v| f64::from(*v)).collect(),
            hi: hi.iter().map(|v| f64::from(*v)).collect(),
        };
        let bound: Vec<f64> = if cell {
            self.cell_bound(&lo, &hi, &centre, &int8)
        } else {
            // Interval bounds: the int8 side is itself an interval here, and
            // linear bounds cost four times as much for little.
            let mut stats = LpStats::default();
            let opts = Options {
                crown: false,
                ..self.opts
            };
            let relaxed = relax_net(&self.net, &region, &opts, &mut stats);
            int8.iter()
                .enumerate()
                .map(|(k, [ql, qh])| {
                    let [fl, fh] = relaxed.bound(&self.net.head, k, &opts, &mut stats).best();
                    if fl.is_nan() || fh.is_nan() {
                        return f64::NAN;
                    }
                    // Differences of f32 values, rounded up.
                    let up = |x: f32, y: f32| super::round::up(f64::from(x) - f64::from(y));
                    up(*qh, fl).max(up(fh, *ql)).max(0.0)
                })
                .collect()
        };
        // Both bounds are sound: keep the smaller, per action (NaN: unknown).
        // The joint one costs several times the separate one: it is computed
        // only where the separate one leaves the region short of the goal and
        // the region is more than a few cells (there splitting down to
        // cells, where the int8 side is exact, is cheaper).
        let cells: f64 = codes
            .iter()
            .map(|c| f64::from(i16::from(c[1]) - i16::from(c[0]) + 1))
            .product();
        let short = self.score(&bound) > 1.0 && cells > JOINT_MIN_CELLS;
        let bound = match &self.joint {
            Some(j) if short => bound
                .iter()
                .zip(j.bound(&region))
                .map(|(a, b)| if a.is_nan() || b < *a { b } else { *a })
                .collect(),
            _ => bound,
        };
        let score = self.score(&bound);
        Region {
            lo,
            hi,
            bound,
            cell,
            score,
        }
    }

    /// A cell's bound: the int8 action is one value `q`, the float action
    /// at the centre `c` is the interpreter's, and anywhere in the cell it
    /// is within `D` of that by the joint difference bound of
    /// [`super::robust::bound`] (the cell's half-widths as the sensor
    /// error): `|q − a_f(o)| ≤ |q − a_f(c)| + D`. Intervals would widen
    /// through every layer's `|W|` even on a box this small.
    fn cell_bound(
        &mut self,
        lo: &[f32],
        hi: &[f32],
        centre: &[f32],
        int8: &[[f32; 2]],
    ) -> Vec<f64> {
        let at = Bounds {
            lo: centre.iter().map(|v| f64::from(*v)).collect(),
            hi: centre.iter().map(|v| f64::from(*v)).collect(),
        };
        let half: Vec<f64> = (0..lo.len())
            .map(|i| {
                let c = f64::from(centre[i]);
                super::round::up(c - f64::from(lo[i])).max(super::round::up(f64::from(hi[i]) - c))
            })
            .collect();
        let opts = Options {
            crown: false,
            ..self.opts
        };
        let d = super::robust::bound(&self.net, &at, &half, &opts);
        self.float.reset();
        let Ok(Action::Continuous(f)) = self.float.act(centre) else {
            return vec![f64::NAN; int8.len()];
        };
        int8.iter()
            .zip(&f)
            .zip(&d)
            .map(|(([q, _], a), d)| {
                let gap = super::round::up((f64::from(*q) - f64::from(*a)).abs());
                super::round::add_up(gap, *d)
            })
            .collect()
    }

    /// Splits `r` at an input-code boundary of its entry with the most codes.
    fn split(&mut self, r: &Region) -> Option<(Region, Region)> {
        let n = r.lo.len();
        let (i, _) = (0..n)
            .map(|i| {
                let (a, b) = (code(self.q, i, r.lo[i]), code(self.q, i, r.hi[i]));
                (i, (i32::from(a) - i32::from(b)).abs())
            })
            .filter(|(_, w)| *w > 0)
            .max_by_key(|(_, w)| *w)?;
        let (c0, c1) = (
            i32::from(code(self.q, i, r.lo[i])),
            i32::from(code(self.q, i, r.hi[i])),
        );
        let mid = (c0 + c1).div_euclid(2);
        // The largest f32 s in the region whose code is on lo's side of mid
        // (codes are monotone in x): bisection over the f32 values between.
        let on_lo_side = |x: f32| {
            let c = i32::from(code(self.q, i, x));
            if c1 >= c0 {
                c <= mid
            } else {
                c > mid
            }
        };
        let key = |x: f32| {
            // An order-preserving map of finite f32 to i64.
            let b = i64::from(x.to_bits());
            if x.is_sign_negative() {
                -(b & 0x7fff_ffff)
            } else {
                b
            }
        };
        let unkey = |k: i64| {
            if k < 0 {
                f32::from_bits((-k) as u32 | 0x8000_0000)
            } else {
                f32::from_bits(k as u32)
            }
        };
        let (mut a, mut b) = (key(r.lo[i]), key(r.hi[i]));
        if !on_lo_side(unkey(a)) || on_lo_side(unkey(b)) {
            return None;
        }
        while b - a > 1 {
            let m = a + (b - a) / 2;
            if on_lo_side(unkey(m)) {
                a = m;
            } else {
                b = m;
            }
        }
        let (mut lh, mut hl) = (r.hi.clone(), r.lo.clone());
        lh[i] = unkey(a);
        hl[i] = unkey(b);
        let left = self.region(r.lo.clone(), lh);
        let right = self.region(hl, r.hi.clone());
        Some((left, right))
    }
}

/// The certified `|a_q − a_f|` over the box of `obs` (a calibration set or a
/// log: observations, or a history model's windows), searched for `seconds`
/// towards a bound within 2× of the largest difference found: what
/// `gpo export --quantize` prints and what `gpo verify replay --quantized`
/// takes as its default tolerance.
pub fn observed_epsilon<'a>(
    model: &Model,
    q: &QModel,
    obs: impl IntoIterator<Item = &'a [f32]>,
    seconds: f64,
) -> crate::Result<Epsilon> {
    let obs: Vec<&[f32]> = obs.into_iter().collect();
    let n = match obs.first() {
        Some(o) if o.len() == model.input_dim() => model.input_dim(),
        _ => model.obs_dim,
    };
    let (low, high) = observed_box(obs, n);
    box_epsilon(model, q, &low, &high, seconds)
}

/// The certified `|a_q − a_f|` over the box `[low, high]`, searched for
/// `seconds` towards a bound within 2× of the largest difference found
/// (what `gpo pipeline --quantize` certifies over its box).
pub fn box_epsilon(
    model: &Model,
    q: &QModel,
    low: &[f64],
    high: &[f64],
    seconds: f64,
) -> crate::Result<Epsilon> {
    let opts = Options {
        time_limit_s: seconds,
        max_branches: usize::MAX,
        ..Options::default()
    };
    epsilon(model, q, low, high, &Goal::Ratio(2.0), &opts)
}

/// Bounds `|a_q − a_f|` over the box `[low, high]` for the float `model`
/// and its int8 `q`, until the [`Goal`] is met (or, for
/// [`Goal::Within`], refuted), or `opts`' time and branch budgets end.
/// The float side is bounded by intervals on regions and by the joint
/// difference bound on cells; `opts` gives the budgets.
pub fn epsilon(
    model: &Model,
    q: &QModel,
    low: &[f64],
    high: &[f64],
    goal: &Goal,
    opts: &Options,
) -> crate::Result<Epsilon> {
    model.validate()?;
    check_pair("quantisation", model, q, low, high)?;
    // A history pair is bounded as the memoryless pair over its window on
    // the stacked box (every window it holds is made of the box's
    // observations); witnesses are windows.
    let (low, high) = (&window_box(model, low)[..], &window_box(model, high)[..]);
    let (model, q) = (&model.windowed(), &q.windowed());
    let target = 1.0;
    let start = Instant::now();
    let n_act = model.head.input_dim();
    let mut s = Search {
        q,
        goal: goal.clone(),
        net: Net::from_model(model),
        opts: Options {
            lp: false,
            lp_tighten: false,
            alpha: false,
            ..*opts
        },
        float: Interpreter::new(model)?,
        int8: QInterpreter::new(q)?,
        joint: super::qdiff::Joint::new(model, q),
        found: vec![0.0; n_act],
        at: vec![Vec::new(); n_act],
        regions: 0,
    };
    let (lo, hi): (Vec<f32>, Vec<f32>) = low
        .iter()
        .zip(high)
        .map(|(l, h)| f32_inside(*l, *h))
        .unzip();
    // A few measurements first, so the first scores mean something.
    for corner in 0..(1usize << lo.len().min(8)) {
        let x: Vec<f32> = (0..lo.len())
            .map(|i| if (corner >> i) & 1 == 1 { hi[i] } else { lo[i] })
            .collect();
        s.measure(&x);
    }
    let mut heap = BinaryHeap::new();
    let mut done: Vec<Region> = Vec::new();
    heap.push(s.region(lo, hi));
    let mut reached_target = false;
    let over_budget = |s: &Search<'_>| {
        s.regions >= opts.max_branches || start.elapsed().as_secs_f64() > opts.time_limit_s
    };
    // Regions are split in batches on every core; the results are merged in
    // batch order, so the outcome does not depend on the threads.
    const BATCH: usize = 32;
    loop {
        let mut batch: Vec<Region> = Vec::with_capacity(BATCH);
        let mut stop = false;
        while batch.len() < BATCH {
            let Some(mut r) = heap.pop() else {
                break;
            };
            // A stored score is stale once `found` has grown: lower it and
            // put the region back, so the top is always a fresh score, the
            // largest.
            let fresh = s.score(&r.bound);
            if fresh < r.score {
                r.score = fresh;
                heap.push(r);
                continue;
            }
            if r.score <= target {
                // The largest fresh score is within target: so is every other.
                heap.push(r);
                stop = true;
                break;
            }
            if r.cell {
                done.push(r);
                continue;
            }
            batch.push(r);
        }
        if batch.is_empty() {
            reached_target = stop || heap.is_empty();
            break;
        }
        if over_budget(&s) || s.refuted() {
            heap.extend(batch);
            break;
        }
        let mut template = s.clone();
        template.found.iter_mut().for_each(|f| *f = 0.0);
        template.regions = 0;
        let results: Vec<_> = batch
            .par_iter()
            .map_init(
                || template.clone(),
                |w, r| {
                    w.found.iter_mut().for_each(|f| *f = 0.0);
                    w.regions = 0;
                    let out = w.split(r);
                    (out, w.found.clone(), w.at.clone(), w.regions)
                },
            )
            .collect();
        let mut children = Vec::with_capacity(2 * results.len());
        for ((out, found, at, n), r) in results.into_iter().zip(batch) {
            s.regions += n;
            for k in 0..found.len() {
                if found[k] > s.found[k] {
                    s.found[k] = found[k];
                    s.at[k] = at[k].clone();
                }
            }
            match out {
                Some((a, b)) => children.extend([a, b]),
                None => done.push(r),
            }
        }
        for mut c in children {
            c.score = s.score(&c.bound);
            heap.push(c);
        }
    }
    // Cells that could not be split may be above target too.
    reached_target &= done.iter().all(|r| s.score(&r.bound) <= target);
    let open = heap.iter().chain(&done).filter(|r| !r.cell).count();
    let cells = heap.iter().chain(&done).filter(|r| r.cell).count();
    let mut eps = vec![0.0f64; n_act];
    for r in heap.iter().chain(&done) {
        for (e, b) in eps.iter_mut().zip(&r.bound) {
            *e = if b.is_nan() || e.is_nan() {
                f64::NAN
            } else {
                e.max(*b)
            };
        }
    }
    Ok(Epsilon {
        epsilon: eps,
        found: s.found,
        at: s.at,
        regions: s.regions,
        cells,
        open,
        reached_target,
        seconds: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A 2-input MLP and its int8 form, calibrated on `[−2, 2]²`.
    fn pair(act: usize, head: usize, seed: u64) -> (Model, QModel) {
        crate::bounds::qdiff::tests::pair(act, head, false, 2, seed)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

        /// No measured difference exceeds the certified ε, wherever the
        /// budget stopped the search (sound at any point).
        #[test]
        fn no_sampled_difference_exceeds_epsilon(
            act in 0usize..4, head in 0usize..3, seed in 0u64..500,
            branches in 1usize..400, w in 0.05f64..1.9,
        ) {
            let (m, q) = pair(act, head, seed);
            let (low, high) = (vec![-w, -0.5 * w], vec![0.3 * w, w]);
            let opts = Options { max_branches: branches, time_limit_s: 30.0, ..Options::default() };
            let e = epsilon(&m, &q, &low, &high, &Goal::Ratio(1.5), &opts).unwrap();
            let mut fi = Interpreter::new(&m).unwrap();
            let mut qi = QInterpreter::new(&q).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for _ in 0..300 {
                let o: Vec<f32> = (0..2).map(|i| f32_inside(rng.gen_range(low[i]..=high[i]), high[i]).0.min(high[i] as f32)).collect();
                if o.iter().zip(&low).any(|(v, l)| f64::from(*v) < *l) { continue; }
                let a = fi.act(&o).unwrap().to_vec();
                let b = qi.act(&o).unwrap().to_vec();
                for k in 0..2 {
                    let d = (f64::from(b[k]) - f64::from(a[k])).abs();
                    prop_assert!(e.epsilon[k].is_finite() && d <= e.epsilon[k], "action {k}: {d} at {o:?} above ε {}", e.epsilon[k]);
                }
            }
            for (f, eps) in e.found.iter().zip(&e.epsilon) {
                prop_assert!(f <= eps);
            }
        }
    }

    #[test]
    fn a_box_past_the_calibrated_range_is_refused() {
        let (m, q) = pair(0, 0, 1);
        let e = epsilon(
            &m,
            &q,
            &[-1.0, -1.0],
            &[9.0, 1.0],
            &Goal::Ratio(2.0),
            &Options::default(),
        )
        .unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("obs box [0]") && text.contains("calibrated input range"),
            "{text}"
        );
    }

    #[test]
    fn requantisation_is_monotone_in_the_accumulator() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..100_000 {
            let m0 = rng.gen_range(1 << 30..=i32::MAX);
            let shift = rng.gen_range(-31i8..=30);
            let a = rng.gen_range(-1 << 24..1 << 24);
            let b = a + rng.gen_range(0..1 << 12);
            assert!(
                requantize(a, m0, shift) <= requantize(b, m0, shift),
                "{a} {b} {m0} {shift}"
            );
        }
    }
}
