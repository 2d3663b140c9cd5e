//! The triangle LP relaxation, solved by clarabel, with a rigorous bound from the dual (Neumaier–Shcherbina).
//!
//! Variables: the input and the output of every operation, each with finite
//! bounds (the input box, then the linear bounds). Constraints: every affine
//! map as two inequalities that allow its f32 rounding bound; every
//! activation by its two parallel lines and, for ReLU and LeakyReLU, the exact
//! hull of the convex side: `y ≥ x`, `y ≥ αx` for α ≤ 1 (with the chord
//! above, the triangle), `y ≤ x`, `y ≤ αx` for α > 1, where leaky ReLU is
//! `min(x, αx)`. The LP
//! therefore contains the linear-bounds relaxation and is at least as tight.
//!
//! The optimum is never read from the solver's primal value. For
//! `min qᵀv s.t. Gv ≤ h, lo ≤ v ≤ hi` and any `z ≥ 0` (clarabel's dual,
//! clipped at 0), `−hᵀz + Σᵢ min(rᵢ·loᵢ, rᵢ·hiᵢ)` with `r = q + Gᵀz` is a
//! lower bound on the optimum, whatever the solver's accuracy; it is
//! evaluated with outward rounding, and `r`'s own f64 error is charged
//! against the variable's box. Every status other than `Solved` is an
//! [`LpError`], never a bound. One solver is kept per LP and only `q` is
//! updated between objectives (presolve off, which allows data updates).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus as SolverStatus0, SupportedConeT,
};

use super::ibp::{affine_rounding, Bounds};
use super::net::{Act, Op, U32};
use super::relax::Lines;
use super::round;

/// How clarabel stopped, when it did not solve the LP: every status other
/// than `Solved` is an outcome, and none of them yields a bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverStatus {
    /// Solved only to the reduced tolerances.
    AlmostSolved,
    /// The primal is infeasible.
    PrimalInfeasible,
    /// The dual is infeasible.
    DualInfeasible,
    /// Infeasible to the reduced tolerances.
    AlmostPrimalInfeasible,
    /// Dual-infeasible to the reduced tolerances.
    AlmostDualInfeasible,
    /// The iteration limit was reached.
    MaxIterations,
    /// The time limit was reached.
    MaxTime,
    /// The step length became too small.
    InsufficientProgress,
    /// A numerical error in the factorisation.
    NumericalError,
    /// Clarabel reported that it had not run.
    Unsolved,
    /// A callback stopped the solver.
    CallbackTerminated,
}

impl SolverStatus {
    /// Ours for clarabel's; `None` for `Solved`.
    fn of(s: SolverStatus0) -> Option<SolverStatus> {
        Some(match s {
            SolverStatus0::Solved => return None,
            SolverStatus0::AlmostSolved => SolverStatus::AlmostSolved,
            SolverStatus0::PrimalInfeasible => SolverStatus::PrimalInfeasible,
            SolverStatus0::DualInfeasible => SolverStatus::DualInfeasible,
            SolverStatus0::AlmostPrimalInfeasible => SolverStatus::AlmostPrimalInfeasible,
            SolverStatus0::AlmostDualInfeasible => SolverStatus::AlmostDualInfeasible,
            SolverStatus0::MaxIterations => SolverStatus::MaxIterations,
            SolverStatus0::MaxTime => SolverStatus::MaxTime,
            SolverStatus0::InsufficientProgress => SolverStatus::InsufficientProgress,
            SolverStatus0::NumericalError => SolverStatus::NumericalError,
            SolverStatus0::Unsolved => SolverStatus::Unsolved,
            SolverStatus0::CallbackTerminated => SolverStatus::CallbackTerminated,
        })
    }
}

impl std::fmt::Display for SolverStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The names clarabel itself prints.
        std::fmt::Debug::fmt(self, f)
    }
}

/// Why an LP gave no bound.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LpError {
    /// Clarabel stopped with a status other than `Solved`.
    #[error("clarabel status {0}")]
    Status(SolverStatus),
    /// Clarabel refused the problem data.
    #[error("clarabel setup: {0}")]
    Setup(String),
}

/// Solver statistics, summed over solves.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LpStats {
    /// LPs solved.
    pub solves: usize,
    /// Interior-point iterations.
    pub iterations: u64,
    /// Seconds in clarabel.
    pub seconds: f64,
    /// Variables of the largest LP.
    pub variables: usize,
    /// Inequalities of the largest LP.
    pub constraints: usize,
}

/// One LP over `ops` with the given bounds and relaxations.
pub struct Lp {
    solver: DefaultSolver<f64>,
    g_t: Vec<Vec<(usize, f64)>>,
    h: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    out_start: usize,
    n: usize,
}

impl std::fmt::Debug for Lp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lp")
            .field("variables", &self.n)
            .field("constraints", &self.h.len())
            .finish()
    }
}

impl Lp {
    /// Builds the LP of `ops` (bounds before each op and after the last in
    /// `bounds`, lines for each activation in `lines`).
    pub fn new(ops: &[Op], bounds: &[Bounds], lines: &[Option<Vec<Lines>>]) -> Result<Lp, LpError> {
        Lp::with_max_iter(ops, bounds, lines, 200)
    }

    /// [`Lp::new`] with an interior-point iteration budget.
    pub fn with_max_iter(
        ops: &[Op],
        bounds: &[Bounds],
        lines: &[Option<Vec<Lines>>],
        max_iter: u32,
    ) -> Result<Lp, LpError> {
        Lp::build(ops, bounds, lines, max_iter, None)
    }

    /// The LP of `ops` with one more variable `t` and the rows `y_i − t ≤ s_i`
    /// for every output `y_i` of the last operation (`slack` = `s`): its
    /// minimum of `t` ([`Lp::minimize_joint`]) bounds `max_i (y_i − s_i)`
    /// from below over the relaxation, all rows at once.
    pub fn joint(
        ops: &[Op],
        bounds: &[Bounds],
        lines: &[Option<Vec<Lines>>],
        slack: &[f64],
    ) -> Result<Lp, LpError> {
        Lp::build(ops, bounds, lines, 200, Some(slack))
    }

    /// A rigorous lower bound of `t` in a [`Lp::joint`] LP.
    pub fn minimize_joint(&mut self, stats: &mut LpStats) -> Result<f64, LpError> {
        let mut q = vec![0.0; self.n];
        q[self.n - 1] = 1.0;
        self.minimize(&q, stats)
    }

    fn build(
        ops: &[Op],
        bounds: &[Bounds],
        lines: &[Option<Vec<Lines>>],
        max_iter: u32,
        joint: Option<&[f64]>,
    ) -> Result<Lp, LpError> {
        let mut offsets = vec![0usize];
        for b in bounds.iter().take(ops.len() + 1) {
            let last = *offsets.last().unwrap_or(&0);
            offsets.push(last + b.len());
        }
        let n_net = offsets[ops.len() + 1];
        let n = n_net + usize::from(joint.is_some());
        // A NaN or infinite bound (an overflow upstream) gives no LP.
        if bounds
            .iter()
            .take(ops.len() + 1)
            .any(|b| b.lo.iter().chain(&b.hi).any(|v| !v.is_finite()))
        {
            return Err(LpError::Setup("a variable has a non-finite bound".into()));
        }
        let (mut lo, mut hi): (Vec<f64>, Vec<f64>) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for b in bounds.iter().take(ops.len() + 1) {
            lo.extend(&b.lo);
            hi.extend(&b.hi);
        }
        // t's box: t ≥ y_i − s_i for every i, so max_i (lo_i − s_i) ≤ t ≤ max_i (hi_i − s_i).
        if let Some(slack) = joint {
            let out = offsets[ops.len()];
            let (mut t_lo, mut t_hi) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            for (i, s_i) in slack.iter().enumerate() {
                t_lo = t_lo.max(round::add_dn(lo[out + i], -s_i));
                t_hi = t_hi.max(round::add_up(hi[out + i], -s_i));
            }
            lo.push(t_lo);
            hi.push(t_hi);
        }
        // Rows of G as sparse (col, value) lists, and h.
        let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
        let mut h = Vec::new();
        let mut push = |row: Vec<(usize, f64)>, rhs: f64| {
            rows.push(row);
            h.push(rhs);
        };
        for (i, op) in ops.iter().enumerate() {
            let (xi, yi) = (offsets[i], offsets[i + 1]);
            match op {
                Op::Affine { w, b } => {
                    let delta = affine_rounding(w, b, &bounds[i]);
                    for o in 0..b.len() {
                        let mut row: Vec<(usize, f64)> = vec![(yi + o, 1.0)];
                        row.extend(
                            (0..w.ncols())
                                .filter(|c| w[(o, *c)] != 0.0)
                                .map(|c| (xi + c, -w[(o, c)])),
                        );
                        let neg: Vec<(usize, f64)> = row.iter().map(|(c, v)| (*c, -v)).collect();
                        push(row, round::add_up(b[o], delta[o]));
                        push(neg, round::add_up(-b[o], delta[o]));
                    }
                }
                Op::Act(f) => {
                    let ls = lines[i].as_ref().map_or(&[][..], Vec::as_slice);
                    for (j, ln) in ls.iter().enumerate() {
                        let (x, y) = (xi + j, yi + j);
                        // y ≥ k_lo·x + lo  ⇔  k_lo·x − y ≤ −lo ;  y ≤ kx + hi  ⇔  y − kx ≤ hi
                        push(vec![(x, ln.k_lo), (y, -1.0)], -ln.lo);
                        push(vec![(y, 1.0), (x, -ln.k)], ln.hi);
                        let alpha = match f {
                            Act::Relu => Some(0.0),
                            Act::LeakyRelu(a) => Some(*a),
                            _ => None,
                        };
                        if let Some(a) = alpha {
                            let m = bounds[i].lo[j].abs().max(bounds[i].hi[j].abs());
                            let e = round::mul_up(round::mul_up(U32, m), a.abs());
                            if a <= 1.0 {
                                // max(x, αx), convex: y ≥ x and y ≥ αx (the lower hull),
                                // with α·x's rounding.
                                push(vec![(x, 1.0), (y, -1.0)], e);
                                push(vec![(x, a), (y, -1.0)], e);
                            } else {
                                // min(x, αx), concave: y ≤ x and y ≤ αx (the upper hull).
                                push(vec![(y, 1.0), (x, -1.0)], e);
                                push(vec![(y, 1.0), (x, -a)], e);
                            }
                        }
                    }
                }
            }
        }
        if let Some(slack) = joint {
            let out = offsets[ops.len()];
            for (i, s_i) in slack.iter().enumerate() {
                // y_i − t ≤ s_i
                push(vec![(out + i, 1.0), (n_net, -1.0)], *s_i);
            }
        }
        // Variable boxes, so the solver's problem is bounded.
        for v in 0..n {
            push(vec![(v, 1.0)], hi[v]);
            push(vec![(v, -1.0)], -lo[v]);
        }
        let m = rows.len();
        let mut g_t: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        let (mut ri, mut ci, mut vv) = (Vec::new(), Vec::new(), Vec::new());
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row {
                g_t[*c].push((r, *v));
                ri.push(r);
                ci.push(*c);
                vv.push(*v);
            }
        }
        let a = CscMatrix::new_from_triplets(m, n, ri, ci, vv);
        let p = CscMatrix::zeros((n, n));
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .max_iter(max_iter)
            .build()
            .map_err(|e| LpError::Setup(e.to_string()))?;
        let q = vec![0.0; n];
        let solver = DefaultSolver::new(
            &p,
            &q,
            &a,
            &h,
            &[SupportedConeT::NonnegativeConeT(m)],
            settings,
        )
        .map_err(|e| LpError::Setup(e.to_string()))?;
        Ok(Lp {
            solver,
            g_t,
            h,
            lo,
            hi,
            out_start: offsets[ops.len()],
            n,
        })
    }

    /// Variables and inequalities.
    pub fn size(&self) -> (usize, usize) {
        (self.n, self.h.len())
    }

    /// A rigorous lower bound of `qᵀv` over the LP.
    fn minimize(&mut self, q: &[f64], stats: &mut LpStats) -> Result<f64, LpError> {
        self.solver
            .update_q(&q.to_vec())
            .map_err(|e| LpError::Setup(format!("{e:?}")))?;
        self.solver.solve();
        let sol = &self.solver.solution;
        stats.solves += 1;
        stats.iterations += u64::from(sol.iterations);
        stats.seconds += sol.solve_time;
        let (n, m) = self.size();
        stats.variables = stats.variables.max(n);
        stats.constraints = stats.constraints.max(m);
        if let Some(status) = SolverStatus::of(sol.status) {
            return Err(LpError::Status(status));
        }
        // Any z ≥ 0 gives a valid bound; NaN from the solver gives NaN (unknown).
        let z: Vec<f64> = sol
            .z
            .iter()
            .map(|v| if v.is_nan() { f64::NAN } else { v.max(0.0) })
            .collect();
        let mut bound = 0.0f64;
        for (zi, hi) in z.iter().zip(&self.h) {
            bound = round::add_dn(bound, round::mul_dn(-hi, *zi));
        }
        for (v, qv) in q.iter().enumerate() {
            // r = q + Gᵀz, computed with error at most γₖ·(|q| + Σ|g·z|) plus
            // underflow; the exact r's term min(r·lo, r·hi) is then at least
            // the computed one less that error times max(|lo|, |hi|).
            let col = &self.g_t[v];
            let r = qv + col.iter().map(|(row, g)| g * z[*row]).sum::<f64>();
            let mut size = qv.abs();
            for (row, g) in col {
                size = round::add_up(size, round::mul_up(g.abs(), z[*row]));
            }
            let err = round::add_up(
                round::mul_up(round::gamma64(col.len() + 1), size),
                round::underflow(col.len() + 1),
            );
            let (lo, hi) = (self.lo[v], self.hi[v]);
            let term = round::mul_dn(r, lo).min(round::mul_dn(r, hi));
            let reach = round::mul_up(err, lo.abs().max(hi.abs()));
            bound = round::add_dn(bound, round::add_dn(term, -reach));
        }
        Ok(bound)
    }

    /// Rigorous `[min, max]` of output `k` of the last operation.
    pub fn output_bounds(&mut self, k: usize, stats: &mut LpStats) -> Result<(f64, f64), LpError> {
        let mut q = vec![0.0; self.n];
        q[self.out_start + k] = 1.0;
        let lo = self.minimize(&q, stats)?;
        q[self.out_start + k] = -1.0;
        let hi = -self.minimize(&q, stats)?;
        Ok((lo, hi))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::bounds::crown::crown;
    use crate::bounds::ibp::propagate;
    use nalgebra::DMatrix;

    fn small() -> (Vec<Op>, Bounds) {
        let ops = vec![
            Op::Affine {
                w: DMatrix::from_row_slice(2, 2, &[1.0, -2.0, 0.5, 1.5]),
                b: vec![0.1, -0.2],
            },
            Op::Act(Act::Relu),
            Op::Affine {
                w: DMatrix::from_row_slice(1, 2, &[1.0, -1.0]),
                b: vec![0.0],
            },
        ];
        (
            ops,
            Bounds {
                lo: vec![-1.0, -1.0],
                hi: vec![1.0, 1.0],
            },
        )
    }

    #[test]
    fn a_stopped_solver_gives_a_status_not_a_bound() {
        let (ops, input) = small();
        let c = crown(&ops, &input, &propagate(&ops, &input));
        let mut stats = LpStats::default();
        let mut lp = Lp::with_max_iter(&ops, &c.bounds, &c.lines, 1).unwrap();
        match lp.output_bounds(0, &mut stats) {
            Err(LpError::Status(s)) => assert_eq!(s, SolverStatus::MaxIterations),
            other => panic!("{other:?}"),
        }
        let mut lp = Lp::new(&ops, &c.bounds, &c.lines).unwrap();
        let (lo, hi) = lp.output_bounds(0, &mut stats).unwrap();
        // The exact range on a grid lies inside the rigorous bound.
        for i in 0..=50 {
            for j in 0..=50 {
                let (x, y) = (-1.0 + i as f64 / 25.0, -1.0 + j as f64 / 25.0);
                let h = [
                    (x - 2.0 * y + 0.1).max(0.0),
                    (0.5 * x + 1.5 * y - 0.2).max(0.0),
                ];
                let out = h[0] - h[1];
                assert!(out >= lo && out <= hi, "{out} outside [{lo}, {hi}]");
            }
        }
    }
}
