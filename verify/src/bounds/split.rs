//! Input-splitting branch and bound for one clause on a feed-forward network: sub-domains bounded in parallel batches, each by forward linear bounds and one backward pass for the clause's rows.
//!
//! Per sub-domain (a box): [`forward`] bounds every hidden unit at
//! `O(width² · d)`, then one backward pass ([`crown::backward_lower`]) from
//! the clause's rows only gives their lower bounds and the input
//! coefficients of those bounds. A row whose lower bound (less the head's
//! slack) is above 0 makes the clause unreachable there. Otherwise two
//! candidates are run on the interpreter — the box's centre and the corner
//! that minimises the linear lower bound of the row nearest to refutation —
//! and the box is split on the side where `|coefficient| · width` of that
//! row is largest (the linear bound's "smear", as ReluVal's and α,β-CROWN's
//! input splits do), so sides the row barely depends on are left whole.
//!
//! Sub-domains are taken depth first from a stack, up to [`BATCH`] at a
//! time, and bounded side by side on every core (rayon); results are
//! consumed in stack order, so the search is deterministic.

use std::sync::Arc;
use std::time::Instant;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use nalgebra::DMatrix;
use rayon::prelude::*;

use super::attack::{margin, outputs, snap};
use super::crown;
use super::forward::{self, RowMajor};
use super::ibp::Bounds;
use super::net::Op;
use super::query::{confirm, refuted, Case, Witness};
use super::{BabStats, Options};

/// Sub-domains bounded per batch: enough to keep two cores busy, few enough
/// that a depth-first search stays depth first.
pub const BATCH: usize = 64;

/// How a search ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Found {
    /// Every sub-domain refuted: the clause is unreachable on the box.
    Refuted,
    /// A counterexample, confirmed on a fresh interpreter.
    Sat(Witness),
    /// The budget ran out, or a region too small to split stayed undecided.
    Open(String),
}

/// What one clause's search needs.
#[derive(Debug)]
pub struct Clause<'a> {
    /// The model, for candidates.
    pub model: &'a Model,
    /// The network with the clause's rows `a·y − b` as its last affine map.
    pub ops: &'a [Op],
    /// The case (its box and inequalities).
    pub case: &'a Case,
    /// Its index, for the witness.
    pub index: usize,
    /// The head's rounding slack per row (see `query::head_slack`).
    pub slack: &'a [f64],
}

/// The result of bounding one sub-domain.
enum Verdict {
    Refuted,
    Candidate(Vec<f32>),
    /// Split on this side (`None`: too small to split); the region's boxes, which hold in its halves.
    Split(Option<usize>, Arc<Vec<Bounds>>),
}

/// A region to bound and the boxes of the region it was split from.
type Item = (Bounds, usize, Option<Arc<Vec<Bounds>>>);

/// Searches `root` for a point where the clause holds, or proves there is
/// none. `bab` counts sub-domains (`branches`), refuted ones (`certified`)
/// and those left when the budget ran out (`open`); the returned count is
/// of interpreter evaluations.
pub fn search(
    c: &Clause<'_>,
    root: &Bounds,
    opts: &Options,
    start: Instant,
    bab: &mut BabStats,
) -> (Found, usize) {
    let prepared = forward::prepare(c.ops);
    let mut stack: Vec<Item> = vec![(root.clone(), 0usize, None)];
    let mut evaluations = 0;
    let mut tiny = 0usize;
    while !stack.is_empty() {
        if bab.branches >= opts.max_branches || start.elapsed().as_secs_f64() > opts.time_limit_s {
            bab.open += stack.len();
            let why = format!(
                "case {}: budget reached ({} branches, {:.1} s) with {} regions open",
                c.index,
                bab.branches,
                start.elapsed().as_secs_f64(),
                stack.len()
            );
            return (Found::Open(why), evaluations);
        }
        let take = BATCH.min(stack.len()).min(opts.max_branches - bab.branches);
        let batch: Vec<Item> = stack.split_off(stack.len() - take);
        let verdicts: Vec<(Verdict, usize)> = batch
            .par_iter()
            .map_init(
                || Interpreter::new(c.model).ok(),
                |interp, (r, _, prior)| {
                    decide(
                        c,
                        &prepared,
                        r,
                        root,
                        prior.as_deref().map(Vec::as_slice),
                        interp.as_mut(),
                    )
                },
            )
            .collect();
        bab.branches += take;
        // Children are pushed in reverse so that the batch's first region's
        // are taken first next time.
        let mut children = Vec::new();
        for ((r, depth, _), (v, n)) in batch.into_iter().zip(verdicts) {
            bab.depth = bab.depth.max(depth);
            evaluations += n;
            match v {
                Verdict::Refuted => bab.certified += 1,
                Verdict::Candidate(obs) => {
                    if let Some(y) = confirm(c.model, c.case, &obs, &[]) {
                        let w = Witness {
                            case: c.index,
                            obs,
                            hidden: vec![],
                            y,
                        };
                        return (Found::Sat(w), evaluations);
                    }
                    bab.unconfirmed += 1;
                    let (a, b) = r.split(widest(&r, root).unwrap_or(0));
                    children.push((a, depth + 1, None));
                    children.push((b, depth + 1, None));
                }
                Verdict::Split(Some(i), boxes) => {
                    let (a, b) = r.split(i);
                    children.push((a, depth + 1, Some(Arc::clone(&boxes))));
                    children.push((b, depth + 1, Some(boxes)));
                }
                Verdict::Split(None, _) => tiny += 1,
            }
        }
        stack.extend(children.into_iter().rev());
    }
    if tiny > 0 {
        bab.open += tiny;
        let why = format!(
            "case {}: {tiny} regions too small to split were neither refuted nor a counterexample",
            c.index
        );
        return (Found::Open(why), evaluations);
    }
    (Found::Refuted, evaluations)
}

/// Bounds one sub-domain and, unless refuted, tries its candidates and picks its split.
fn decide(
    c: &Clause<'_>,
    prepared: &[Option<RowMajor>],
    r: &Bounds,
    root: &Bounds,
    prior: Option<&[Bounds]>,
    interp: Option<&mut Interpreter>,
) -> (Verdict, usize) {
    let m = c.case.clause.len();
    let fwd = forward::forward(c.ops, prepared, r, true, prior);
    let (lo, lam) = crown::backward_lower(
        c.ops,
        &fwd.bounds,
        &fwd.lines,
        &fwd.charges,
        DMatrix::identity(m, m),
    );
    let out = fwd.bounds.last().map_or(&[][..], |b| b.lo.as_slice());
    let rows: Vec<[f64; 2]> = (0..m)
        .map(|k| {
            [
                lo[k].max(out.get(k).copied().unwrap_or(f64::NEG_INFINITY)),
                f64::INFINITY,
            ]
        })
        .collect();
    if refuted(&c.case.clause, &rows, c.slack).is_some() {
        return (Verdict::Refuted, 0);
    }
    // Rows each reachable may not be together: if the sum of every row is
    // above the sum of their slacks everywhere, some row is above its slack
    // at every point (a conjunction refuted jointly; strict rows count as
    // non-strict here, which only makes this weaker).
    let mut sum_lam = None;
    if m > 1 {
        let (sum, sl) = crown::backward_lower(
            c.ops,
            &fwd.bounds,
            &fwd.lines,
            &fwd.charges,
            DMatrix::from_element(1, m, 1.0),
        );
        let slack: f64 = c.slack.iter().sum();
        let slack = super::round::add_up(slack, super::round::sum_error(m, slack));
        if super::round::add_dn(sum[0], -slack) > 0.0 {
            return (Verdict::Refuted, 0);
        }
        sum_lam = Some(sl);
    }
    // The row nearest to refutation (its lower bound highest).
    let k = (0..m)
        .max_by(|a, b| {
            let s = |k: usize| rows[k][0] - c.slack[k];
            s(*a).total_cmp(&s(*b))
        })
        .unwrap_or(0);
    let mut tried = 0;
    if let Some(interp) = interp {
        // Every row must hold at a counterexample: the corner that
        // minimises their sum's linear bound is tried as well.
        let by_sum = sum_lam.as_ref().map(|sl| corner(r, sl, 0));
        for obs in candidates(r, &lam, k).into_iter().chain(by_sum) {
            tried += 1;
            if holds(c.case, interp, &obs) {
                return (Verdict::Candidate(obs), tried);
            }
        }
    }
    let best = smear(r, &lam, k);
    // The row's lower bound rises by about |coefficient|·width/2 when a
    // side is halved, unless the gap comes from the hidden units'
    // relaxations: then no side's smear is worth it and the widest goes.
    let gap = c.slack[k] - rows[k][0];
    let best = best.filter(|i| 0.5 * lam[(k, *i)].abs() * (r.hi[*i] - r.lo[*i]) >= 0.25 * gap);
    (
        Verdict::Split(best.or_else(|| widest(r, root)), Arc::new(fwd.bounds)),
        tried,
    )
}

/// The corner of `r` that minimises row `k`'s linear lower bound (input
/// coefficients `lam`), then the centre, as f32 points inside `r`.
fn candidates(r: &Bounds, lam: &DMatrix<f64>, k: usize) -> [Vec<f32>; 2] {
    let centre: Vec<f64> = (0..r.len())
        .map(|i| 0.5 * r.lo[i] + 0.5 * r.hi[i])
        .collect();
    [corner(r, lam, k), point(centre, r)]
}

/// The corner of `r` that minimises row `k`'s linear lower bound, as an f32 point inside `r`.
fn corner(r: &Bounds, lam: &DMatrix<f64>, k: usize) -> Vec<f32> {
    let x = (0..r.len())
        .map(|i| if lam[(k, i)] > 0.0 { r.lo[i] } else { r.hi[i] })
        .collect();
    point(x, r)
}

/// `x` snapped into `r` as f32.
fn point(mut x: Vec<f64>, r: &Bounds) -> Vec<f32> {
    snap(&mut x, r);
    x.iter().map(|v| *v as f32).collect()
}

/// The splittable side of `r` with the largest smear `|lam[k][i]|·width_i` (none if every smear is 0).
fn smear(r: &Bounds, lam: &DMatrix<f64>, k: usize) -> Option<usize> {
    (0..r.len())
        .filter(|i| splittable(r, *i))
        .map(|i| (i, lam[(k, i)].abs() * (r.hi[i] - r.lo[i])))
        .filter(|(_, s)| s.is_finite() && *s > 0.0)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Whether the clause holds at `obs` on this interpreter (confirmed later on a fresh one).
fn holds(case: &Case, interp: &mut Interpreter, obs: &[f32]) -> bool {
    let Some(y) = outputs(interp, obs) else {
        return false;
    };
    case.clause.iter().all(|q| {
        let m = margin(&q.a, q.b, &y);
        if q.strict {
            m < 0.0
        } else {
            m <= 0.0
        }
    })
}

/// Whether side `i` has a midpoint strictly inside it.
fn splittable(r: &Bounds, i: usize) -> bool {
    let mid = 0.5 * r.lo[i] + 0.5 * r.hi[i];
    r.lo[i] < mid && mid < r.hi[i]
}

/// The splittable side widest relative to the root's.
fn widest(r: &Bounds, root: &Bounds) -> Option<usize> {
    (0..r.len()).filter(|i| splittable(r, *i)).max_by(|a, b| {
        let rel = |i: usize| (r.hi[i] - r.lo[i]) / (root.hi[i] - root.lo[i]).max(1e-300);
        rel(*a).total_cmp(&rel(*b))
    })
}

/// Certified bounds on one linear function of a network's output over a box, tightened by splitting.
#[derive(Debug, Clone, PartialEq)]
pub struct Range {
    /// `[min, max]` of `c · output` over the box, certified (rigorous, outward).
    pub certified: [f64; 2],
    /// The smallest and largest values the runtime gave at the points tried
    /// (inside the certified interval; their distance to it is what is left).
    pub seen: [f64; 2],
    /// Sub-domains bounded, both ends together.
    pub branches: usize,
}

/// Budget and stopping rule of [`range`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBudget {
    /// Stop an end once the certified bound is within this of a value seen.
    pub tol: f64,
    /// Sub-domains per end.
    pub max_branches: usize,
    /// Seconds per end.
    pub seconds: f64,
}

/// Certified `[min, max]` of `c · output of ops` over `root` (`ops` the
/// feed-forward network up to its head's input, as `model` runs it):
/// best-first branch and bound on the input box for each end, the region
/// with the worst bound split first (on the side of largest smear), until
/// the bound is within `tol` of a value the runtime gave at a centre or
/// corner, or the budget ends. Every region is bounded as in [`search`]:
/// forward bounds, backward refinement of inexact units, a parent's boxes.
pub fn range(model: &Model, ops: &[Op], root: &Bounds, c: &[f64], budget: &RangeBudget) -> Range {
    let prepared = forward::prepare(ops);
    let neg: Vec<f64> = c.iter().map(|v| -v).collect();
    let (hi, seen_hi, n_hi) = maximum(model, ops, &prepared, root, c, budget);
    let (lo, seen_lo, n_lo) = maximum(model, ops, &prepared, root, &neg, budget);
    Range {
        certified: [-lo, hi],
        seen: [-seen_lo, seen_hi],
        branches: n_hi + n_lo,
    }
}

/// A region on the best-first heap, by its upper bound.
struct Open {
    upper: f64,
    region: Bounds,
    prior: Option<Arc<Vec<Bounds>>>,
}

impl PartialEq for Open {
    fn eq(&self, o: &Self) -> bool {
        self.upper.total_cmp(&o.upper).is_eq()
    }
}
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.upper.total_cmp(&o.upper)
    }
}

/// An upper bound of `c · output` over one region, the best value seen at
/// its candidates, the side to split and the region's boxes.
type Upper = (f64, f64, Option<usize>, Arc<Vec<Bounds>>);

/// [`Upper`] for one region.
fn upper_bound(
    ops: &[Op],
    prepared: &[Option<RowMajor>],
    r: &Bounds,
    prior: Option<&[Bounds]>,
    c: &[f64],
    interp: Option<&mut Interpreter>,
) -> Upper {
    let fwd = forward::forward(ops, prepared, r, true, prior);
    let n = c.len();
    let neg = DMatrix::from_fn(1, n, |_, j| -c[j]);
    let (lo, lam) = crown::backward_lower(ops, &fwd.bounds, &fwd.lines, &fwd.charges, neg);
    // From the output box too (IBP and forward forms); every product and
    // sum is rounded up, so the total is an upper bound as it stands.
    let out = fwd.bounds.last().cloned().unwrap_or_else(|| r.clone());
    let mut from_box = 0.0f64;
    for (j, cj) in c.iter().enumerate() {
        let t = if *cj >= 0.0 {
            super::round::mul_up(*cj, out.hi[j])
        } else {
            super::round::mul_up(*cj, out.lo[j])
        };
        from_box = super::round::add_up(from_box, t);
    }
    let upper = (-lo[0]).min(if from_box.is_nan() {
        f64::INFINITY
    } else {
        from_box
    });
    let upper = if lo[0].is_nan() { f64::NAN } else { upper };
    let mut seen = f64::NEG_INFINITY;
    if let Some(interp) = interp {
        // The corner minimises the linear lower bound of −c·out: it maximises c·out's.
        for obs in candidates(r, &lam, 0) {
            if let Ok(y) = interp.head_input(&obs) {
                let v: f64 = c.iter().zip(y).map(|(a, y)| a * f64::from(*y)).sum();
                seen = seen.max(v);
            }
        }
    }
    let side = smear(r, &lam, 0).or_else(|| widest(r, r));
    (upper, seen, side, Arc::new(fwd.bounds))
}

/// One end of [`range`]: a certified upper bound of `c · output`, the best value seen, and the regions bounded.
fn maximum(
    model: &Model,
    ops: &[Op],
    prepared: &[Option<RowMajor>],
    root: &Bounds,
    c: &[f64],
    budget: &RangeBudget,
) -> (f64, f64, usize) {
    let start = Instant::now();
    let mut interp = Interpreter::new(model).ok();
    let (u, mut seen, side, boxes) = upper_bound(ops, prepared, root, None, c, interp.as_mut());
    let mut heap = std::collections::BinaryHeap::new();
    // The largest bound of a region that was dropped (no side left to split).
    let mut dropped = f64::NEG_INFINITY;
    let mut branches = 1;
    if u.is_nan() {
        return (f64::NAN, seen, branches);
    }
    let push = |heap: &mut std::collections::BinaryHeap<Open>,
                dropped: &mut f64,
                r: Bounds,
                u: f64,
                side: Option<usize>,
                boxes: Arc<Vec<Bounds>>| match side {
        Some(i) => {
            let (a, b) = r.split(i);
            for region in [a, b] {
                heap.push(Open {
                    upper: u,
                    region,
                    prior: Some(Arc::clone(&boxes)),
                });
            }
        }
        None => *dropped = dropped.max(u),
    };
    push(&mut heap, &mut dropped, root.clone(), u, side, boxes);
    loop {
        let top = heap
            .peek()
            .map_or(f64::NEG_INFINITY, |o| o.upper)
            .max(dropped);
        if top - seen <= budget.tol
            || branches >= budget.max_branches
            || start.elapsed().as_secs_f64() > budget.seconds
            || heap.is_empty()
        {
            return (top, seen, branches);
        }
        let take = BATCH.min(heap.len());
        let batch: Vec<Open> = (0..take).filter_map(|_| heap.pop()).collect();
        let results: Vec<Upper> = batch
            .par_iter()
            .map_init(
                || Interpreter::new(model).ok(),
                |it, o| {
                    upper_bound(
                        ops,
                        prepared,
                        &o.region,
                        o.prior.as_deref().map(Vec::as_slice),
                        c,
                        it.as_mut(),
                    )
                },
            )
            .collect();
        branches += take;
        for (o, (u, s, side, boxes)) in batch.into_iter().zip(results) {
            seen = seen.max(s);
            // A region's bound never rises above its parent's.
            let u = if u.is_nan() { o.upper } else { u.min(o.upper) };
            push(&mut heap, &mut dropped, o.region, u, side, boxes);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::bounds::net::Segment;
    use crate::bounds::query::{rows_net, Ineq};
    use gpo_export::model::ActionHead;
    use gpo_export::network::Layer;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    fn relu_model(seed: u64, d: usize, width: usize, outputs: usize) -> Model {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut dense = |o: usize, i: usize| Layer::Dense {
            weight: (0..o)
                .map(|_| (0..i).map(|_| rng.gen_range(-1.0f32..1.0)).collect())
                .collect(),
            bias: (0..o).map(|_| rng.gen_range(-0.3f32..0.3)).collect(),
        };
        let layers = vec![
            dense(width, d),
            Layer::Relu,
            dense(width, width),
            Layer::Relu,
            dense(outputs, width),
        ];
        let provenance = crate::bounds::test_provenance();
        Model::new(provenance, d, layers, ActionHead::Identity { outputs })
    }

    /// Interpreter outputs over a grid of `n` points a side.
    fn grid(m: &Model, lo: &[f64], hi: &[f64], n: usize) -> Vec<(Vec<f32>, Vec<f32>)> {
        let mut it = Interpreter::new(m).unwrap();
        let d = lo.len();
        (0..n.pow(d as u32))
            .map(|mut k| {
                let x: Vec<f32> = (0..d)
                    .map(|i| {
                        let s = k % n;
                        k /= n;
                        (lo[i] + (hi[i] - lo[i]) * s as f64 / (n - 1) as f64) as f32
                    })
                    .collect();
                let y = outputs(&mut it, &x).unwrap();
                (x, y)
            })
            .collect()
    }

    fn run(m: &Model, case: &Case) -> (Found, BabStats) {
        let net = rows_net(m, &case.clause);
        let [Segment::Ops(ops)] = net.segments.as_slice() else {
            panic!("a feed-forward net has one segment")
        };
        let slack = vec![0.0; case.clause.len()];
        let c = Clause {
            model: m,
            ops,
            case,
            index: 0,
            slack: &slack,
        };
        let root = Bounds {
            lo: case.obs_low.clone(),
            hi: case.obs_high.clone(),
        };
        let opts = Options {
            max_branches: 20_000,
            time_limit_s: 20.0,
            ..Options::default()
        };
        let mut bab = BabStats::default();
        let (f, _) = search(&c, &root, &opts, Instant::now(), &mut bab);
        (f, bab)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]
        // "y0 ≥ t" with t just above or below the grid's maximum, so the
        // search has to split: a refutation is never contradicted by the
        // grid, and a witness holds on the interpreter.
        #[test]
        fn refutations_survive_sampling_and_witnesses_hold(seed in 0u64..10_000, above in any::<bool>()) {
            let m = relu_model(seed, 3, 12, 2);
            let (lo, hi) = (vec![-1.0; 3], vec![1.0; 3]);
            let pts = grid(&m, &lo, &hi, 9);
            let max = pts.iter().map(|(_, y)| f64::from(y[0])).fold(f64::MIN, f64::max);
            let t = if above { max + 0.02 } else { max - 0.02 };
            // y0 ≥ t  ⟺  −y0 ≤ −t.
            let case = Case { obs_low: lo, obs_high: hi, clause: vec![Ineq { a: vec![-1.0, 0.0], b: -t, strict: false }] };
            let (found, bab) = run(&m, &case);
            match found {
                Found::Refuted => {
                    prop_assert!(above, "refuted, but the grid reaches {max} ≥ {t}");
                    prop_assert!(bab.branches > 1, "no split needed: the case is too easy to test the search");
                }
                Found::Sat(w) => {
                    let y = outputs(&mut Interpreter::new(&m).unwrap(), &w.obs).unwrap();
                    prop_assert!(f64::from(y[0]) >= t, "witness gives {} < {t}", y[0]);
                }
                Found::Open(why) => prop_assert!(false, "undecided: {why}"),
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(8))]
        // The certified range contains every grid value and every value the
        // search saw, and splitting tightens the root's bound.
        #[test]
        fn certified_ranges_contain_every_sampled_output(seed in 0u64..10_000, w in 0.05f64..1.0) {
            let m = relu_model(seed, 3, 12, 2);
            let net = crate::bounds::net::Net::from_model(&m);
            let [Segment::Ops(ops)] = net.segments.as_slice() else { panic!() };
            let (lo, hi) = (vec![-w, 0.0, -0.2], vec![w, w, 0.3]);
            let c = [0.5, -1.0];
            let budget = RangeBudget { tol: 1e-3, max_branches: 600, seconds: 10.0 };
            let region = Bounds { lo: lo.clone(), hi: hi.clone() };
            let r = range(&m, ops, &region, &c, &budget);
            let root = range(&m, ops, &region, &c, &RangeBudget { max_branches: 1, ..budget });
            prop_assert!(r.certified[0] <= r.seen[0] && r.seen[1] <= r.certified[1], "{r:?}");
            for (_, y) in grid(&m, &lo, &hi, 9) {
                let v = c[0] * f64::from(y[0]) + c[1] * f64::from(y[1]);
                prop_assert!(r.certified[0] <= v && v <= r.certified[1], "{v} outside {r:?}");
            }
            prop_assert!(root.certified[0] <= r.certified[0] && r.certified[1] <= root.certified[1], "{r:?} vs {root:?}");
            let gap = |x: &Range| (x.certified[1] - x.seen[1]) + (x.seen[0] - x.certified[0]);
            prop_assert!(gap(&r) <= 2e-3 || gap(&r) < 0.5 * gap(&root), "{r:?} vs {root:?}");
        }
    }

    #[test]
    fn a_conjunction_no_row_refutes_alone_is_refuted_by_their_sum() {
        // y0 ≤ t0 and y1 ≤ t1 where each is reachable alone but, with
        // y1 = 1 − y0 exactly on the box, not both: y0 ≤ 0.4 and −y0 ≤ −0.7.
        let provenance = crate::bounds::test_provenance();
        let layers = vec![Layer::Dense {
            weight: vec![vec![1.0], vec![-1.0]],
            bias: vec![0.0, 1.0],
        }];
        let m = Model::new(provenance, 1, layers, ActionHead::Identity { outputs: 2 });
        let case = Case {
            obs_low: vec![0.0],
            obs_high: vec![1.0],
            clause: vec![
                Ineq {
                    a: vec![1.0, 0.0],
                    b: 0.4,
                    strict: false,
                },
                Ineq {
                    a: vec![0.0, 1.0],
                    b: 0.3,
                    strict: false,
                },
            ],
        };
        // y0 ≤ 0.4 and 1 − y0 ≤ 0.3 (y0 ≥ 0.7): impossible, decided at the root.
        let (found, bab) = run(&m, &case);
        assert_eq!(found, Found::Refuted);
        assert_eq!(bab.branches, 1);
        // y0 ≤ 0.4 and y0 ≥ 0.35: x = 0.375 satisfies both.
        let mut sat = case.clone();
        sat.clause[1].b = 0.65;
        let (found, _) = run(&m, &sat);
        assert!(matches!(found, Found::Sat(_)), "{found:?}");
    }
}
