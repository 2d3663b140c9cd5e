//! Branch and bound on the observation box: split until every region is proved, a confirmed counterexample turns up, or the budget ends.

use std::time::Instant;

use super::attack::{self, Point, Probe};
use super::ibp::Bounds;
use super::lp::LpStats;
use super::net::Net;
use super::outcome::{BabStats, Status};
use super::{bound_deciding, within, Options, Property};

/// What [`branch_and_bound`] searches with besides the property.
pub(crate) struct Search<'a, 'p> {
    /// The interpreter the attack and the split heuristic evaluate.
    pub probe: &'a mut Probe<'p>,
    /// A region of observations → the full search region (hidden states appended).
    pub full: &'a dyn Fn(&Bounds) -> Bounds,
    /// Re-runs a candidate counterexample on a fresh interpreter: `Some` only
    /// if it really leaves the limits there.
    pub confirm: &'a dyn Fn(Point) -> Option<Point>,
}

/// Splits `region` depth-first. A region whose tightest bound is inside the
/// limits is proved; otherwise the attack looks for a point there, and a
/// point that does not reproduce on a fresh interpreter is counted in
/// [`BabStats::unconfirmed`] and the region is split as if none was found,
/// so a spurious candidate can neither end the search nor refute the property.
pub(crate) fn branch_and_bound(
    net: &Net,
    region: &Bounds,
    p: &Property,
    opts: &Options,
    search: Search<'_, '_>,
    stats: &mut LpStats,
    start: Instant,
) -> (Status, BabStats) {
    let Search {
        probe,
        full,
        confirm,
    } = search;
    let mut bab = BabStats::default();
    let mut stack = vec![(region.clone(), 0usize)];
    // Inside branch and bound the LP (tens of milliseconds on a few hundred
    // neurons) and the slope optimisation cost more than the splits they save
    // (see query.rs): the root had them; linear bounds decide the branches.
    let opts = &Options {
        lp: false,
        lp_tighten: false,
        alpha: false,
        ..*opts
    };
    while let Some((r, depth)) = stack.pop() {
        if bab.branches >= opts.max_branches || start.elapsed().as_secs_f64() > opts.time_limit_s {
            bab.open = stack.len() + 1;
            let reason = format!(
                "budget reached ({} branches, {:.1} s): {} regions proved, {} open",
                bab.branches,
                start.elapsed().as_secs_f64(),
                bab.certified,
                bab.open
            );
            return (Status::Unknown { reason }, bab);
        }
        bab.branches += 1;
        bab.depth = bab.depth.max(depth);
        let b = bound_deciding(net, &r, p.action, opts, stats, &|a| {
            within(a, p.low, p.high)
        });
        if within(b.best(), p.low, p.high) {
            bab.certified += 1;
            continue;
        }
        if opts.attack {
            let seed = opts.seed ^ (bab.branches as u64).wrapping_mul(0x9e37_79b9);
            if let Some(cx) = attack::search(probe, &full(&r), p.low, p.high, 8, 8, seed) {
                match confirm(cx) {
                    Some(cx) => {
                        bab.open = stack.len();
                        return (Status::Violated { counterexample: cx }, bab);
                    }
                    None => bab.unconfirmed += 1,
                }
            }
        }
        let (left, right) = split(&r, region, probe, full);
        stack.push((left, depth + 1));
        stack.push((right, depth + 1));
    }
    (Status::Certified { by: "bab".into() }, bab)
}

/// Halves `r` where width (relative to the whole `region`) times sensitivity
/// (a central difference at the centre) is largest.
fn split(
    r: &Bounds,
    region: &Bounds,
    probe: &mut Probe<'_>,
    full: &dyn Fn(&Bounds) -> Bounds,
) -> (Bounds, Bounds) {
    let fr = full(r);
    let centre: Vec<f64> = fr
        .lo
        .iter()
        .zip(&fr.hi)
        .map(|(l, h)| 0.5 * l + 0.5 * h)
        .collect();
    let mut best = (0usize, -1.0f64);
    for i in 0..r.len() {
        let w = r.hi[i] - r.lo[i];
        let mut xp = centre.clone();
        let mut xm = centre.clone();
        xp[i] = centre[i] + 0.25 * w;
        xm[i] = centre[i] - 0.25 * w;
        let s = f64::from((probe.eval(&xp).0 - probe.eval(&xm).0).abs());
        let score = w * (s + 1e-9) / (region.hi[i] - region.lo[i]).max(1e-300);
        if score > best.1 {
            best = (i, score);
        }
    }
    r.split(best.0)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use gpo_export::interp::Interpreter;
    use gpo_export::model::{ActionHead, Model};
    use gpo_export::network::Layer;

    /// `a = clip(x, ±10)` on `x ∈ [−1, 1]`, which leaves `[−0.5, 0.5]` at both ends.
    fn setup() -> (Model, Property, Options) {
        let provenance = crate::bounds::test_provenance();
        let layers = vec![Layer::Dense {
            weight: vec![vec![1.0]],
            bias: vec![0.0],
        }];
        let head = ActionHead::GaussianMean {
            low: vec![-10.0],
            high: vec![10.0],
        };
        let p = Property {
            name: "p".into(),
            action: 0,
            low: -0.5,
            high: 0.5,
            obs_low: vec![-1.0],
            obs_high: vec![1.0],
            required: true,
        };
        let opts = Options {
            max_branches: 16,
            ..Options::default()
        };
        (Model::new(provenance, 1, layers, head), p, opts)
    }

    fn run(confirm: &dyn Fn(Point) -> Option<Point>) -> (Status, BabStats) {
        let (model, p, opts) = setup();
        let net = Net::from_model(&model);
        let mut interp = Interpreter::new(&model).unwrap();
        let mut probe = Probe {
            interp: &mut interp,
            k: 0,
            rows: None,
            hidden: vec![],
            evaluations: 0,
        };
        let region = Bounds {
            lo: p.obs_low.clone(),
            hi: p.obs_high.clone(),
        };
        let full = |r: &Bounds| r.clone();
        let search = Search {
            probe: &mut probe,
            full: &full,
            confirm,
        };
        let mut stats = LpStats::default();
        branch_and_bound(&net, &region, &p, &opts, search, &mut stats, Instant::now())
    }

    #[test]
    fn a_confirmed_candidate_ends_the_search() {
        let (status, bab) = run(&|cx| Some(cx));
        assert!(matches!(status, Status::Violated { .. }), "{status:?}");
        assert_eq!((bab.branches, bab.unconfirmed), (1, 0));
    }

    #[test]
    fn an_unconfirmed_candidate_neither_ends_the_search_nor_refutes() {
        // Every candidate is rejected: the search must go on splitting until
        // the budget, and never answer `Violated`.
        let (status, bab) = run(&|_| None);
        assert!(matches!(status, Status::Unknown { .. }), "{status:?}");
        assert_eq!(bab.branches, 16, "{bab:?}");
        assert!(bab.unconfirmed >= 2, "{bab:?}");
        assert!(bab.depth >= 2, "{bab:?}");
    }
}
