//! Bound certification: does action `k` stay within `[low, high]` for every observation in a box?
//!
//! Methods, in order of cost, each usable alone: interval bound propagation
//! ([`ibp`]), backward linear bounds ([`crown`]), the triangle LP solved by
//! clarabel with a dual-rigorous optimum ([`lp`]), branch and bound on the
//! input box, and counterexample search ([`attack`]). All bound the *pre-head*
//! value and then apply the runtime's monotone head to the f32 ends, so heads
//! are exact. Soundness covers the f32 arithmetic of `gpo-runtime` ([`net`]).
//! A GRU policy is certified for one step over every hidden state in
//! `[−1, 1]^H` ([`gru`]). Linear output properties, "the chosen action stays
//! k" and VNNLIB queries reuse [`bound`] on rows appended to the network
//! ([`query`], [`vnnlib`]).

pub mod alpha;
pub mod attack;
mod bab;
pub mod certificate;
pub mod crown;
pub mod decimal;
pub mod derive;
pub mod diff;
pub mod forward;
pub mod gru;
pub mod ibp;
pub mod lp;
pub mod net;
pub mod outcome;
mod property;
pub mod qdiff;
pub mod quant;
pub mod query;
pub mod relax;
pub mod robust;
pub mod round;
pub mod spec;
pub mod split;
pub mod vnnlib;

use std::time::Instant;

use gpo_export::interp::Interpreter;
use gpo_export::model::{ActionHead, Model};
use serde::Serialize;

use attack::{Point, Probe};
use ibp::Bounds;
use lp::{Lp, LpStats};
use net::{Net, Op, Segment};
pub use outcome::{BabStats, Bounded, MethodBound, PropertyResult, Status};
pub use property::{Property, PropertyError};

/// A placeholder provenance for models built in tests.
#[cfg(test)]
pub(crate) fn test_provenance() -> gpo_export::model::Provenance {
    gpo_export::model::Provenance {
        checkpoint_sha256: "0".repeat(64),
        task: "t".into(),
        algo: "a".into(),
        seed: 0,
        env_steps: 0,
    }
}

/// Which methods run, and the budgets. Interval bound propagation always
/// runs: it is nearly free and the other methods intersect with it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Options {
    /// Backward linear bounds.
    pub crown: bool,
    /// Linear bounds with the unstable ReLUs' lower slopes optimised per
    /// output (α-CROWN), where the plain ones do not decide.
    pub alpha: bool,
    /// The clarabel LP on the final segment.
    pub lp: bool,
    /// Tighten every intermediate layer by LPs first (one LP per neuron and side).
    pub lp_tighten: bool,
    /// Branch and bound on the observation box.
    pub bab: bool,
    /// Counterexample search.
    pub attack: bool,
    /// Branch budget.
    pub max_branches: usize,
    /// Time budget per property (s).
    pub time_limit_s: f64,
    /// Seed of the search.
    pub seed: u64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            crown: true,
            alpha: true,
            lp: true,
            lp_tighten: false,
            bab: true,
            attack: true,
            max_branches: 4000,
            time_limit_s: 60.0,
            seed: 0,
        }
    }
}

/// Method names for [`Options::select`].
pub const METHODS: [&str; 7] = [
    "ibp",
    "crown",
    "alpha-crown",
    "lp",
    "lp-tighten",
    "bab",
    "attack",
];

impl Options {
    /// These options with only the named methods on (IBP always runs: the
    /// others intersect with it); `Err` names an unknown method.
    pub fn select(mut self, methods: &[String]) -> Result<Options, crate::UnknownName> {
        if let Some(bad) = methods.iter().find(|m| !METHODS.contains(&m.as_str())) {
            return Err(crate::UnknownName::new("a method", bad, &METHODS));
        }
        let has = |x: &str| methods.iter().any(|m| m == x);
        self.crown = has("crown");
        self.alpha = has("alpha-crown");
        self.lp_tighten = has("lp-tighten");
        self.lp = has("lp") || self.lp_tighten;
        self.bab = has("bab");
        self.attack = has("attack");
        Ok(self)
    }
}

/// The next f32 towards −∞ (`up = false`) or +∞ of a finite `x` (MSRV 1.85 lacks `next_up`).
pub(crate) fn f32_step(x: f32, up: bool) -> f32 {
    if x == 0.0 {
        let tiny = f32::from_bits(1);
        return if up { tiny } else { -tiny };
    }
    let bits = x.to_bits();
    // Away from zero is +1 in the bit pattern, towards zero −1.
    if (x > 0.0) == up {
        f32::from_bits(bits + 1)
    } else {
        f32::from_bits(bits - 1)
    }
}

/// The largest f32 ≤ `x` and the smallest f32 ≥ `y`.
pub fn f32_outward(x: f64, y: f64) -> (f32, f32) {
    let mut a = x as f32;
    if f64::from(a) > x {
        a = f32_step(a, false);
    }
    let mut b = y as f32;
    if f64::from(b) < y {
        b = f32_step(b, true);
    }
    (a, b)
}

/// The action interval for a pre-head interval, through the runtime's head.
///
/// The tanh head is `scale_unit(tanh(x))`: `scale_unit` is monotone (each f32
/// operation is), but the runtime's tanh is only monotone within its error:
/// for `x ∈ [a, b]`, `tanh(x) ≥ tanh_exact(a) − ε ≥ tanh(a) − 2ε`, and the
/// same above, with `ε = TANH_MAX_ERROR`.
///
/// A NaN end (a bound that overflowed, or an operation without a value)
/// means unknown: the interval is `[NaN, NaN]`, inside no limits.
pub fn head_range(head: &ActionHead, k: usize, lo: f64, hi: f64) -> [f32; 2] {
    if lo.is_nan() || hi.is_nan() {
        return [f32::NAN; 2];
    }
    let (a, b) = f32_outward(lo, hi);
    match head {
        ActionHead::TanhGaussianMean { low, high } => {
            let e = 2.0 * gpo_runtime::activation::TANH_MAX_ERROR;
            let ta = f64::from(gpo_runtime::activation::tanh(a)) - e;
            let tb = f64::from(gpo_runtime::activation::tanh(b)) + e;
            let (ta, tb) = f32_outward(ta.max(-1.0), tb.min(1.0));
            [
                gpo_runtime::head::scale_unit(ta, low[k], high[k]),
                gpo_runtime::head::scale_unit(tb, low[k], high[k]),
            ]
        }
        ActionHead::GaussianMean { low, high } => [
            gpo_runtime::head::gaussian_mean_value(a, low[k], high[k]),
            gpo_runtime::head::gaussian_mean_value(b, low[k], high[k]),
        ],
        ActionHead::CategoricalArgmax { .. } | ActionHead::Identity { .. } => [a, b],
    }
}

/// The network relaxed over a region once: the last segment's operations,
/// IBP's output box and (with linear bounds or the LP) its linear-bounds
/// relaxation, from which every output's bound is read.
#[derive(Debug)]
pub struct Relaxed<'n> {
    /// The last segment's operations (empty if the net ends in a GRU).
    ops: &'n [Op],
    /// IBP's box of the outputs.
    ibp: Bounds,
    /// The last segment's linear bounds, boxes and lines.
    crown: Option<crown::Crown>,
}

/// Relaxes `net` over `region` (observations) with the chosen methods.
pub fn relax_net<'n>(
    net: &'n Net,
    region: &Bounds,
    opts: &Options,
    stats: &mut LpStats,
) -> Relaxed<'n> {
    let mut cur_ibp = region.clone();
    let mut cur = region.clone();
    let last = net.segments.len() - 1;
    for (s, seg) in net.segments.iter().enumerate() {
        match seg {
            Segment::Gru(cell) => {
                cur = gru::step(cell, &cur);
                cur_ibp = gru::step(cell, &cur_ibp);
            }
            Segment::Ops(ops) => {
                let ib = ibp::propagate(ops, &cur_ibp);
                let out_ibp = ib.last().cloned().unwrap_or_else(|| cur_ibp.clone());
                // The same box (no linear bounds before, or a first segment): the same pass.
                let ib_from_cur = if cur == cur_ibp {
                    ib
                } else {
                    ibp::propagate(ops, &cur)
                };
                let cr = (opts.crown || opts.lp || opts.alpha).then(|| {
                    if opts.lp_tighten {
                        crown::crown_with(
                            ops,
                            &cur,
                            &ib_from_cur,
                            &mut |prefix, bounds, lines, b| {
                                tighten(prefix, bounds, lines, b, stats)
                            },
                        )
                    } else {
                        crown::crown(ops, &cur, &ib_from_cur)
                    }
                });
                if s == last {
                    return Relaxed {
                        ops,
                        ibp: out_ibp,
                        crown: cr,
                    };
                }
                cur = cr.map_or(out_ibp.clone(), |c| {
                    c.bounds.last().cloned().unwrap_or(out_ibp.clone())
                });
                cur_ibp = out_ibp;
            }
        }
    }
    // The net ends in a GRU (or has nothing): its box is the output.
    Relaxed {
        ops: &[],
        ibp: cur_ibp,
        crown: None,
    }
}

impl Relaxed<'_> {
    /// The methods' bounds of output `k` (the LP is solved here, per output).
    pub fn bound(
        &self,
        head: &ActionHead,
        k: usize,
        opts: &Options,
        stats: &mut LpStats,
    ) -> Bounded {
        let m = |lo: f64, hi: f64| MethodBound {
            pre_head: [lo, hi],
            action: head_range(head, k, lo, hi),
        };
        let out = |c: &crown::Crown| c.bounds.last().cloned().unwrap_or_else(|| self.ibp.clone());
        let crown_b = self.crown.as_ref().filter(|_| opts.crown).map(|c| {
            let o = out(c);
            m(o.lo[k], o.hi[k])
        });
        let alpha_b = if opts.alpha && !self.ops.is_empty() {
            self.crown.as_ref().and_then(|c| {
                let n = out(c).len();
                let e = |sign: f64| {
                    let mut row = vec![0.0; n];
                    row[k] = sign;
                    alpha::lower(self.ops, &c.bounds, &c.lines, &row)
                };
                let (lo, hi) = (e(1.0)?, -e(-1.0)?);
                // Never looser than the linear bounds it started from.
                let o = out(c);
                Some(m(lo.max(o.lo[k]), hi.min(o.hi[k])))
            })
        } else {
            None
        };
        let lp_b = if opts.lp && !self.ops.is_empty() {
            self.crown.as_ref().map(|c| {
                Lp::new(self.ops, &c.bounds, &c.lines)
                    .and_then(|mut lp| lp.output_bounds(k, stats))
                    .map(|(lo, hi)| {
                        // Never looser than the bounds the LP was built on.
                        let o = out(c);
                        m(lo.max(o.lo[k]), hi.min(o.hi[k]))
                    })
            })
        } else {
            None
        };
        Bounded {
            ibp: m(self.ibp.lo[k], self.ibp.hi[k]),
            crown: crown_b,
            alpha_crown: alpha_b,
            lp: lp_b,
        }
    }

    /// A rigorous lower bound of `min over the region of max_i (y_i − s_i)`
    /// for the outputs `y` (one LP over all of them, with `t ≥ y_i − s_i`):
    /// above 0, no point makes every `y_i ≤ s_i` at once, even where each
    /// row alone can. `None` without an LP (or when it fails).
    pub fn joint_lower(&self, slack: &[f64], stats: &mut LpStats) -> Option<f64> {
        let c = self.crown.as_ref()?;
        if self.ops.is_empty() {
            return None;
        }
        Lp::joint(self.ops, &c.bounds, &c.lines, slack)
            .and_then(|mut lp| lp.minimize_joint(stats))
            .ok()
    }
}

/// Bounds the pre-head value `k` over `region` (observations) with the chosen methods.
pub fn bound(net: &Net, region: &Bounds, k: usize, opts: &Options, stats: &mut LpStats) -> Bounded {
    relax_net(net, region, opts, stats).bound(&net.head, k, opts, stats)
}

/// [`bound`], cheapest method first, stopping at the first whose action
/// interval `decides` (e.g. lies inside the limits): IBP, then linear
/// bounds, then the LP, each only if the ones before did not decide. The
/// methods not run are absent from the result.
pub fn bound_deciding(
    net: &Net,
    region: &Bounds,
    k: usize,
    opts: &Options,
    stats: &mut LpStats,
    decides: &dyn Fn([f32; 2]) -> bool,
) -> Bounded {
    let cheap = Options {
        crown: false,
        lp: false,
        lp_tighten: false,
        ..*opts
    };
    let b = relax_net(net, region, &cheap, stats).bound(&net.head, k, &cheap, stats);
    if decides(b.ibp.action) || !(opts.crown || opts.lp || opts.alpha) {
        return b;
    }
    let relaxed = relax_net(net, region, opts, stats);
    let linear = Options {
        lp: false,
        alpha: false,
        ..*opts
    };
    let b = relaxed.bound(&net.head, k, &linear, stats);
    if b.crown.is_some_and(|c| decides(c.action)) || !(opts.lp || opts.alpha) {
        return b;
    }
    let optimised = Options { lp: false, ..*opts };
    let b = relaxed.bound(&net.head, k, &optimised, stats);
    if b.alpha_crown.is_some_and(|c| decides(c.action)) || !opts.lp {
        return b;
    }
    relaxed.bound(&net.head, k, opts, stats)
}

/// LP-tightens the bounds after the last op of `prefix` (a failed LP keeps the bound it had).
fn tighten(
    prefix: &[Op],
    bounds: &[Bounds],
    lines: &[Option<Vec<relax::Lines>>],
    b: Bounds,
    stats: &mut LpStats,
) -> Bounds {
    let mut with = bounds.to_vec();
    with.push(b.clone());
    let Ok(mut lp) = Lp::new(prefix, &with, lines) else {
        return b;
    };
    let mut out = b.clone();
    for j in 0..b.len() {
        if let Ok((lo, hi)) = lp.output_bounds(j, stats) {
            out.lo[j] = out.lo[j].max(lo);
            out.hi[j] = out.hi[j].min(hi);
        }
    }
    out
}

fn within(b: [f32; 2], low: f32, high: f32) -> bool {
    b[0] >= low && b[1] <= high
}

/// Re-runs a counterexample on a fresh interpreter: `Some` only if the
/// controller's action there really leaves the limits (and is the one reported).
fn confirm(model: &Model, p: &Property, cx: Point) -> Option<Point> {
    let inside = cx
        .obs
        .iter()
        .enumerate()
        .all(|(i, v)| f64::from(*v) >= p.obs_low[i] && f64::from(*v) <= p.obs_high[i])
        && cx.hidden.iter().flatten().all(|h| (-1.0..=1.0).contains(h));
    if !inside {
        return None;
    }
    let mut interp = Interpreter::new(model).ok()?;
    for (s, h) in interp.state_mut().iter_mut().zip(&cx.hidden) {
        s.copy_from_slice(h);
    }
    let a = interp.act(&cx.obs).ok()?.to_vec().get(p.action).copied()?;
    (a.to_bits() == cx.action.to_bits() && !(a >= p.low && a <= p.high)).then_some(cx)
}

/// The search region of a recurrent policy: the observation box, then
/// `[−1, 1]` for every hidden unit of each GRU layer (`hidden` sizes).
pub(crate) fn with_hidden(r: &Bounds, hidden: &[usize]) -> Bounds {
    let mut s = r.clone();
    for h in hidden {
        s.lo.extend(std::iter::repeat_n(-1.0, *h));
        s.hi.extend(std::iter::repeat_n(1.0, *h));
    }
    s
}

/// `p` over a history model's window: its per-step box repeated `k`
/// times, oldest slot first (the layout of `Model::history`).
pub fn stacked(p: &Property, k: usize) -> Property {
    let rep = |v: &[f64]| v.repeat(k);
    Property {
        obs_low: rep(&p.obs_low),
        obs_high: rep(&p.obs_high),
        ..p.clone()
    }
}

/// Certifies one property of `model`.
///
/// A history model is certified as the memoryless model over its window
/// ([`Model::windowed`]) on the stacked box ([`stacked`]): every window the
/// controller can hold is made of observations from the box (an episode's
/// start repeats its first one), so no state is over-approximated; the
/// result states the stacked box, and a counterexample is a whole window.
/// A property that gives one side per window slot (a window box) speaks of
/// the windows inside it, e.g. of an angle that grows across the window.
///
/// The model is validated and the property checked against it before any
/// bound is computed ([`Property::check`]).
pub fn certify(model: &Model, p: &Property, opts: &Options) -> crate::Result<PropertyResult> {
    model.validate()?;
    p.check(model)?;
    if let Some(k) = model.history {
        // A window box is already the windowed model's box.
        let windowed = if p.obs_low.len() == k * model.obs_dim {
            p.clone()
        } else {
            stacked(p, k)
        };
        return certify(&model.windowed(), &windowed, opts);
    }
    let start = Instant::now();
    let mut interp = Interpreter::new(model)?;
    let net = Net::from_model(model);
    let hidden: Vec<usize> = interp.state().iter().map(Vec::len).collect();
    let mut probe = Probe {
        interp: &mut interp,
        k: p.action,
        rows: None,
        hidden: hidden.clone(),
        evaluations: 0,
    };
    let region = Bounds {
        lo: p.obs_low.clone(),
        hi: p.obs_high.clone(),
    };
    let full = |r: &Bounds| with_hidden(r, &hidden);
    let mut stats = LpStats::default();
    // The LP (seconds on wide networks) only where IBP and linear bounds do not decide.
    let bounds = bound_deciding(&net, &region, p.action, opts, &mut stats, &|a| {
        within(a, p.low, p.high)
    });
    let finish = |status, bab, stats, evaluations| PropertyResult {
        property: p.clone(),
        hidden_box: (!hidden.is_empty()).then_some([-1.0, 1.0]),
        status,
        bounds: bounds.clone(),
        bab,
        lp: stats,
        evaluations,
        seconds: start.elapsed().as_secs_f64(),
    };
    if opts.attack {
        let found = attack::search(
            &mut probe,
            &full(&region),
            p.low,
            p.high,
            512,
            40,
            opts.seed,
        );
        if let Some(cx) = found.and_then(|cx| confirm(model, p, cx)) {
            let n = probe.evaluations;
            return Ok(finish(
                Status::Violated { counterexample: cx },
                None,
                stats,
                n,
            ));
        }
    }
    let by = [
        ("ibp", Some(bounds.ibp)),
        ("crown", bounds.crown),
        ("alpha-crown", bounds.alpha_crown),
        ("lp", bounds.lp.clone().and_then(Result::ok)),
    ]
    .into_iter()
    .find(|(_, b)| b.is_some_and(|b| within(b.action, p.low, p.high)));
    if let Some((name, _)) = by {
        let n = probe.evaluations;
        return Ok(finish(
            Status::Certified { by: name.into() },
            None,
            stats,
            n,
        ));
    }
    if !opts.bab {
        let n = probe.evaluations;
        let reason = format!(
            "the tightest bound {:?} is not inside [{}, {}] and branch and bound is off",
            bounds.best(),
            p.low,
            p.high
        );
        return Ok(finish(Status::Unknown { reason }, None, stats, n));
    }
    let confirm_here = |cx| confirm(model, p, cx);
    let search = bab::Search {
        probe: &mut probe,
        full: &full,
        confirm: &confirm_here,
    };
    let (status, bab) = bab::branch_and_bound(&net, &region, p, opts, search, &mut stats, start);
    let n = probe.evaluations;
    Ok(finish(status, Some(bab), stats, n))
}
