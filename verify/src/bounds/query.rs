//! Output properties beyond per-action limits: is an unsafe set of linear inequalities on `y` reachable from an input box?
//!
//! A [`Query`] is a disjunction of [`Case`]s, each an input box and a clause
//! (a conjunction of [`Ineq`]s `a·y ≤ b`, or `<`), in VNN-COMP's sense: the
//! answer is `sat` if some observation of some case's box makes every
//! inequality of its clause hold (a counterexample, re-run through the
//! interpreter), `unsat` if that is proved impossible, `unknown` otherwise.
//! `y` is the action of a continuous or identity head and the logits of an
//! argmax head. A spec's "`c·y ≤ d` must hold" and "the chosen action stays
//! `k`" are queries whose clauses are the ways to break them.
//!
//! Proof: the row `a·y − b` is appended to the network as an affine map (after
//! the head's `tanh` or clamp, written as operations), so every method of
//! [`super::bound`] bounds it, and a clause is impossible on a region when
//! one of its rows is provably positive there (non-negative for `<`). The f32
//! rounding of the head's affine tail is covered by [`head_slack`]; branch
//! and bound splits the box until every region is proved.

use std::time::Instant;

use gpo_export::interp::Interpreter;
use gpo_export::model::{ActionHead, Model};
use nalgebra::DMatrix;
use serde::Serialize;

use super::attack::{self, margin, outputs, Probe};
use super::ibp::Bounds;
use super::lp::LpStats;
use super::net::{Act, Net, Op, Segment, U32};
use super::{relax_net, split, with_hidden, BabStats, Options};

/// `a·y ≤ b`, or `a·y < b` when `strict`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ineq {
    /// Coefficients, one per output.
    pub a: Vec<f64>,
    /// Right-hand side.
    pub b: f64,
    /// `<` instead of `≤`.
    pub strict: bool,
}

/// An input box and the clause that is unsafe on it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    /// Observation box, raw units.
    pub obs_low: Vec<f64>,
    /// Observation box, raw units.
    pub obs_high: Vec<f64>,
    /// Every inequality holds: unsafe.
    pub clause: Vec<Ineq>,
}

/// A disjunction of cases.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Query {
    /// Name for reports.
    pub name: String,
    /// The cases; the query is `sat` if any one is.
    pub cases: Vec<Case>,
}

impl Query {
    /// "`a_i·y ≤ b_i` for every row, everywhere in the box": broken where one row exceeds.
    pub fn all_hold(
        name: String,
        low: Vec<f64>,
        high: Vec<f64>,
        rows: &[(Vec<f64>, f64)],
    ) -> Query {
        let cases = rows
            .iter()
            .map(|(a, b)| Case {
                obs_low: low.clone(),
                obs_high: high.clone(),
                // a·y > b ⟺ −a·y < −b.
                clause: vec![Ineq {
                    a: a.iter().map(|x| -x).collect(),
                    b: -b,
                    strict: true,
                }],
            })
            .collect();
        Query { name, cases }
    }

    /// "The argmax stays `k`" over `n` logits (ties go to the lowest index):
    /// broken where `y_j ≥ y_k` for some `j < k` or `y_j > y_k` for some `j > k`.
    pub fn argmax_stays(name: String, low: Vec<f64>, high: Vec<f64>, k: usize, n: usize) -> Query {
        let cases = (0..n)
            .filter(|j| *j != k)
            .map(|j| {
                let mut a = vec![0.0; n];
                a[k] = 1.0;
                a[j] = -1.0;
                Case {
                    obs_low: low.clone(),
                    obs_high: high.clone(),
                    // y_k − y_j ≤ 0 (j < k) or < 0 (j > k).
                    clause: vec![Ineq {
                        a,
                        b: 0.0,
                        strict: j > k,
                    }],
                }
            })
            .collect();
        Query { name, cases }
    }
}

/// A point where a case's clause holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Witness {
    /// Which case.
    pub case: usize,
    /// Observation, raw units (serialised as exact decimals: [`super::decimal`]).
    #[serde(serialize_with = "super::decimal::vec")]
    pub obs: Vec<f32>,
    /// Hidden state per GRU layer, if any.
    #[serde(serialize_with = "super::decimal::nested")]
    pub hidden: Vec<Vec<f32>>,
    /// `y` there (action, or logits of an argmax head).
    pub y: Vec<f32>,
}

/// The answer, VNN-COMP's words.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "answer", rename_all = "snake_case")]
pub enum Answer {
    /// A counterexample, confirmed on the interpreter.
    Sat {
        /// The point.
        witness: Witness,
    },
    /// No case is reachable.
    Unsat {
        /// Per case, the method that proved it (`ibp`, `crown`, `lp`, `bab`).
        by: Vec<String>,
    },
    /// Neither within the budget.
    Unknown {
        /// Why.
        reason: String,
    },
}

/// The outcome of one query.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QueryResult {
    /// The query.
    pub query: Query,
    /// The answer.
    #[serde(flatten)]
    pub answer: Answer,
    /// Per case: the tightest bounds on each row `a·y − b` over the whole box.
    pub row_bounds: Vec<Vec<[f64; 2]>>,
    /// Branch and bound, summed over cases.
    pub bab: BabStats,
    /// Clarabel.
    pub lp: LpStats,
    /// Interpreter evaluations of the search.
    pub evaluations: usize,
    /// Wall time (s).
    pub seconds: f64,
}

/// Width of `y` for a model's head.
pub fn output_dim(head: &ActionHead) -> usize {
    head.input_dim()
}

/// Sound slack for row `a`: the runtime evaluates the tanh head's affine tail
/// `low + (high − low)·(0.5·(t + 1))` in f32 (at most 4 roundings of values
/// below `2·max(|low|, |high|)`), while the appended map is exact; clamps,
/// identity and argmax heads need none.
pub fn head_slack(head: &ActionHead, a: &[f64]) -> f64 {
    match head {
        ActionHead::TanhGaussianMean { low, high } => a
            .iter()
            .zip(low.iter().zip(high))
            .map(|(c, (l, h))| c.abs() * 8.0 * U32 * 2.0 * f64::from(l.abs().max(h.abs())))
            .sum(),
        _ => 0.0,
    }
}

/// The model's network followed by the head as operations and the rows
/// `a_i·y − b_i`; the last segment's outputs are the rows.
pub fn rows_net(model: &Model, clause: &[Ineq]) -> Net {
    let mut net = Net::from_model(model);
    let n = output_dim(&model.head);
    let m = clause.len();
    let diag =
        |v: &dyn Fn(usize) -> f64| DMatrix::from_fn(n, n, |i, j| if i == j { v(i) } else { 0.0 });
    let mut ops = Vec::new();
    // y = W·u + c after these ops, with u the last op's output.
    let (w, c): (DMatrix<f64>, Vec<f64>) = match &model.head {
        ActionHead::TanhGaussianMean { low, high } => {
            ops.push(Op::Act(Act::Tanh));
            let span = |i: usize| f64::from(high[i]) - f64::from(low[i]);
            (
                diag(&|i| 0.5 * span(i)),
                (0..n).map(|i| f64::from(low[i]) + 0.5 * span(i)).collect(),
            )
        }
        ActionHead::GaussianMean { low, high } => {
            // clamp(x, l, h) = h − relu((h − l) − relu(x − l)), exactly in reals.
            ops.push(Op::Affine {
                w: diag(&|_| 1.0),
                b: low.iter().map(|l| -f64::from(*l)).collect(),
            });
            ops.push(Op::Act(Act::Relu));
            ops.push(Op::Affine {
                w: diag(&|_| -1.0),
                b: (0..n)
                    .map(|i| f64::from(high[i]) - f64::from(low[i]))
                    .collect(),
            });
            ops.push(Op::Act(Act::Relu));
            (
                diag(&|_| -1.0),
                high.iter().map(|h| f64::from(*h)).collect(),
            )
        }
        ActionHead::CategoricalArgmax { .. } | ActionHead::Identity { .. } => {
            (diag(&|_| 1.0), vec![0.0; n])
        }
    };
    let a = DMatrix::from_fn(m, n, |i, j| clause[i].a[j]);
    let rows = &a * &w;
    let b = (0..m)
        .map(|i| (0..n).map(|j| clause[i].a[j] * c[j]).sum::<f64>() - clause[i].b)
        .collect();
    ops.push(Op::Affine { w: rows, b });
    match net.segments.last_mut() {
        Some(Segment::Ops(last)) => last.extend(ops),
        _ => net.segments.push(Segment::Ops(ops)),
    }
    net.head = ActionHead::Identity { outputs: m };
    net
}

/// Whether row bounds `[lo, hi]` (with slack) make a clause impossible.
pub(super) fn refuted(clause: &[Ineq], b: &[[f64; 2]], slack: &[f64]) -> Option<usize> {
    clause.iter().zip(b).zip(slack).position(|((q, r), s)| {
        // Rounded down, so that a lower end at the threshold is not lifted past it.
        let lo = super::round::add_dn(r[0], -s);
        if q.strict {
            lo >= 0.0
        } else {
            lo > 0.0
        }
    })
}

/// Confirms a candidate on a fresh interpreter: inside the box, every inequality holds.
pub(super) fn confirm(
    model: &Model,
    case: &Case,
    obs: &[f32],
    hidden: &[Vec<f32>],
) -> Option<Vec<f32>> {
    let inside = obs
        .iter()
        .enumerate()
        .all(|(i, v)| f64::from(*v) >= case.obs_low[i] && f64::from(*v) <= case.obs_high[i])
        && hidden.iter().flatten().all(|h| (-1.0..=1.0).contains(h));
    if !inside {
        return None;
    }
    let mut interp = Interpreter::new(model).ok()?;
    for (s, h) in interp.state_mut().iter_mut().zip(hidden) {
        s.copy_from_slice(h);
    }
    let y = outputs(&mut interp, obs)?;
    case.clause
        .iter()
        .all(|q| {
            let m = margin(&q.a, q.b, &y);
            if q.strict {
                m < 0.0
            } else {
                m <= 0.0
            }
        })
        .then_some(y)
}

/// Per row of `net`'s output, the tightest `[lo, hi]` over the methods, and the first method that refutes the clause.
fn row_bounds(
    net: &Net,
    region: &Bounds,
    clause: &[Ineq],
    slack: &[f64],
    opts: &Options,
    stats: &mut LpStats,
) -> (Vec<[f64; 2]>, Option<&'static str>) {
    let mut out = Vec::with_capacity(clause.len());
    let mut by: Option<&'static str> = None;
    let relaxed = relax_net(net, region, opts, stats);
    for k in 0..clause.len() {
        let b = relaxed.bound(&net.head, k, opts, stats);
        let methods = [
            ("ibp", Some(b.ibp.pre_head)),
            ("crown", b.crown.map(|m| m.pre_head)),
            ("lp", b.lp.clone().and_then(Result::ok).map(|m| m.pre_head)),
        ];
        let mut best = b.ibp.pre_head;
        for (name, m) in methods {
            if let Some(m) = m {
                best = [best[0].max(m[0]), best[1].min(m[1])];
                let one = [clause[k].clone()];
                if by.is_none() && refuted(&one, &[m], &slack[k..=k]).is_some() {
                    by = Some(name);
                }
            }
        }
        out.push(best);
    }
    // No row is unreachable on its own: the rows together may be (one LP
    // bounds max_i (row_i − slack_i) from below over all of them).
    if by.is_none()
        && clause.len() > 1
        && opts.lp
        && relaxed.joint_lower(slack, stats).is_some_and(|l| l > 0.0)
    {
        by = Some("lp (rows jointly)");
    }
    (out, by)
}

/// Answers `query` for `model`.
///
/// The model is validated and every case checked against it first
/// (`check_query` in `property.rs`): a typed error, never a panic.
pub fn check(model: &Model, query: &Query, opts: &Options) -> crate::Result<QueryResult> {
    model.validate()?;
    super::property::check_query(query, model)?;
    // A history model: the memoryless model over its window, on each case's
    // box repeated per slot, or its own window box (see `bounds::certify`).
    if let Some(k) = model.history {
        let per_slot = |v: &[f64]| {
            if v.len() == k * model.obs_dim {
                v.to_vec()
            } else {
                v.repeat(k)
            }
        };
        let stacked = Query {
            name: query.name.clone(),
            cases: query
                .cases
                .iter()
                .map(|c| Case {
                    obs_low: per_slot(&c.obs_low),
                    obs_high: per_slot(&c.obs_high),
                    clause: c.clause.clone(),
                })
                .collect(),
        };
        return check(&model.windowed(), &stacked, opts);
    }
    let start = Instant::now();
    let mut interp = Interpreter::new(model)?;
    let hidden: Vec<usize> = interp.state().iter().map(Vec::len).collect();
    let mut stats = LpStats::default();
    let mut bab = BabStats::default();
    let mut evaluations = 0;
    let mut all_bounds = Vec::new();
    let mut proved_by = Vec::new();
    let mut unknown: Option<String> = None;
    let full = |r: &Bounds| with_hidden(r, &hidden);
    let finish = |answer, all_bounds, bab, stats, evaluations| QueryResult {
        query: query.clone(),
        answer,
        row_bounds: all_bounds,
        bab,
        lp: stats,
        evaluations,
        seconds: start.elapsed().as_secs_f64(),
    };
    for (ci, case) in query.cases.iter().enumerate() {
        let net = rows_net(model, &case.clause);
        let slack: Vec<f64> = case
            .clause
            .iter()
            .map(|q| head_slack(&model.head, &q.a))
            .collect();
        let rows: Vec<(Vec<f64>, f64)> = case.clause.iter().map(|q| (q.a.clone(), q.b)).collect();
        let mut probe = Probe {
            interp: &mut interp,
            k: 0,
            rows: Some(rows),
            hidden: hidden.clone(),
            evaluations: 0,
        };
        let region = Bounds {
            lo: case.obs_low.clone(),
            hi: case.obs_high.clone(),
        };
        // The clause holds where max_i(a_i·y − b_i) ≤ 0: search for values below the smallest positive f32.
        let (lo_hit, hi_hit) = (f32::from_bits(1), f32::MAX);
        let witness =
            |probe: &mut Probe<'_>, r: &Bounds, samples, steps, seed| -> Option<Witness> {
                let p = attack::search(probe, &full(r), lo_hit, hi_hit, samples, steps, seed)?;
                let y = confirm(model, case, &p.obs, &p.hidden)?;
                Some(Witness {
                    case: ci,
                    obs: p.obs,
                    hidden: p.hidden,
                    y,
                })
            };
        if opts.attack {
            if let Some(w) = witness(&mut probe, &region, 512, 40, opts.seed) {
                evaluations += probe.evaluations;
                all_bounds.push(vec![]);
                return Ok(finish(
                    Answer::Sat { witness: w },
                    all_bounds,
                    bab,
                    stats,
                    evaluations,
                ));
            }
        }
        // Cheapest first: IBP and linear bounds; the slope optimisation and
        // the LP (most of a second on ACAS Xu) only where they may save a
        // search, i.e. not before the input-splitting search of a
        // feed-forward network, which decides more for the same time.
        let split_next = opts.bab && matches!(net.segments.as_slice(), [Segment::Ops(_)]);
        let cheap = Options {
            lp: false,
            lp_tighten: false,
            alpha: false,
            ..*opts
        };
        let (mut whole, mut by) =
            row_bounds(&net, &region, &case.clause, &slack, &cheap, &mut stats);
        if by.is_none() && !split_next && (opts.lp || opts.alpha) {
            (whole, by) = row_bounds(&net, &region, &case.clause, &slack, opts, &mut stats);
        }
        all_bounds.push(whole);
        if let Some(by) = by {
            proved_by.push(by.to_string());
            evaluations += probe.evaluations;
            continue;
        }
        if !opts.bab {
            unknown.get_or_insert(format!(
                "case {ci}: no method refutes the clause on the whole box and branch and bound is off"
            ));
            evaluations += probe.evaluations;
            continue;
        }
        // A feed-forward network: the batched input-splitting search.
        if let [Segment::Ops(ops)] = net.segments.as_slice() {
            let clause = split::Clause {
                model,
                ops,
                case,
                index: ci,
                slack: &slack,
            };
            let (found, n) = split::search(&clause, &region, opts, start, &mut bab);
            evaluations += probe.evaluations + n;
            match found {
                split::Found::Refuted => proved_by.push("bab".into()),
                split::Found::Sat(w) => {
                    return Ok(finish(
                        Answer::Sat { witness: w },
                        all_bounds,
                        bab,
                        stats,
                        evaluations,
                    ))
                }
                split::Found::Open(why) => {
                    unknown.get_or_insert(why);
                }
            }
            continue;
        }
        // Branch and bound on this case's box.
        let branch_opts = Options {
            lp: false,
            lp_tighten: false,
            alpha: false,
            ..*opts
        };
        let mut stack = vec![(region.clone(), 0usize)];
        let mut open = false;
        while let Some((r, depth)) = stack.pop() {
            if bab.branches >= opts.max_branches
                || start.elapsed().as_secs_f64() > opts.time_limit_s
            {
                bab.open += stack.len() + 1;
                unknown.get_or_insert(format!(
                    "case {ci}: budget reached ({} branches, {:.1} s) with {} regions open",
                    bab.branches,
                    start.elapsed().as_secs_f64(),
                    stack.len() + 1
                ));
                open = true;
                break;
            }
            bab.branches += 1;
            bab.depth = bab.depth.max(depth);
            // Inside branch and bound the LP (tens of milliseconds) and the
            // slope optimisation cost more than the splits they save (ACAS Xu
            // 1_1 prop 1: the same 12 369 branches with α-CROWN, 40 % slower):
            // the root had them; linear bounds decide the branches.
            let (b, by) = row_bounds(&net, &r, &case.clause, &slack, &branch_opts, &mut stats);
            if by.is_some() || refuted(&case.clause, &b, &slack).is_some() {
                bab.certified += 1;
                continue;
            }
            if opts.attack {
                let seed = opts.seed ^ (bab.branches as u64).wrapping_mul(0x9e37_79b9);
                if let Some(w) = witness(&mut probe, &r, 8, 8, seed) {
                    evaluations += probe.evaluations;
                    return Ok(finish(
                        Answer::Sat { witness: w },
                        all_bounds,
                        bab,
                        stats,
                        evaluations,
                    ));
                }
            }
            // Split the side that is widest relative to the case's box.
            let i = (0..r.len())
                .max_by(|a, b| {
                    let rel =
                        |i: usize| (r.hi[i] - r.lo[i]) / (region.hi[i] - region.lo[i]).max(1e-300);
                    rel(*a).total_cmp(&rel(*b))
                })
                .unwrap_or(0);
            let (left, right) = r.split(i);
            stack.push((left, depth + 1));
            stack.push((right, depth + 1));
        }
        evaluations += probe.evaluations;
        if !open {
            proved_by.push("bab".into());
        }
    }
    let answer = match unknown {
        Some(reason) => Answer::Unknown { reason },
        None => Answer::Unsat { by: proved_by },
    };
    Ok(finish(answer, all_bounds, bab, stats, evaluations))
}
