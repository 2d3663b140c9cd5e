//! Generalised advantage estimation over a `[T, B]` rollout, distinguishing termination from truncation.
//!
//! For each step `t` of env `b`:
//! `δ_t = r_t + γ·(1 − term_t)·V_next_t − V_t` and
//! `A_t = δ_t + γλ·(1 − done_t)·A_{t+1}`, `done = term ∨ trunc`.
//! `V_next_t` is the value of the state after step `t`: the next step's
//! value inside an episode, `V(final observation)` at a truncation (the
//! episode was cut, not ended, so it still bootstraps), ignored at a
//! termination. Returns (value targets) are `A + V`.

use nalgebra::DMatrix;

/// A rollout's value-related arrays, all `[T, B]` (row = time step).
#[derive(Debug, Clone, Copy)]
pub struct GaeInput<'a> {
    /// Rewards.
    pub rewards: &'a DMatrix<f64>,
    /// `V(s_t)`.
    pub values: &'a DMatrix<f64>,
    /// `V` of the state after step `t` (see the module doc).
    pub next_values: &'a DMatrix<f64>,
    /// 1 where the episode ended at `t` (no bootstrap).
    pub terminated: &'a DMatrix<f64>,
    /// 1 where the episode was cut at `t` (bootstrap from `next_values`).
    pub truncated: &'a DMatrix<f64>,
}

/// Advantages and returns, each `[T, B]`; all envs are processed together a
/// time step (a row) at a time.
pub fn gae(x: GaeInput<'_>, gamma: f64, lambda: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (t_len, b) = x.rewards.shape();
    let mut adv = DMatrix::zeros(t_len, b);
    let mut next_adv = nalgebra::RowDVector::<f64>::zeros(b);
    for t in (0..t_len).rev() {
        let term = x.terminated.row(t);
        let trunc = x.truncated.row(t);
        let not_term = term.map(|v| 1.0 - v);
        let not_done = term.zip_map(&trunc, |a, c| 1.0 - a.max(c));
        let delta = x.rewards.row(t) + (x.next_values.row(t).component_mul(&not_term) * gamma)
            - x.values.row(t);
        let a = delta + next_adv.component_mul(&not_done) * (gamma * lambda);
        adv.set_row(t, &a);
        next_adv = a;
    }
    let returns = &adv + x.values;
    (adv, returns)
}

/// Per-minibatch advantage normalisation: `(A − mean) / (std + 1e-5)`
/// (population std, as the authors' code).
pub fn normalize(adv: &mut [f64]) {
    let n = adv.len() as f64;
    if adv.is_empty() {
        return;
    }
    let mean = adv.iter().sum::<f64>() / n;
    let std = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n).sqrt();
    for a in adv.iter_mut() {
        *a = (*a - mean) / (std + 1e-5);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The textbook loop, one env at a time.
    fn reference(
        r: &[f64],
        v: &[f64],
        nv: &[f64],
        term: &[bool],
        trunc: &[bool],
        g: f64,
        l: f64,
    ) -> Vec<f64> {
        let mut out = vec![0.0; r.len()];
        let mut next = 0.0;
        for t in (0..r.len()).rev() {
            let boot = if term[t] { 0.0 } else { nv[t] };
            let delta = r[t] + g * boot - v[t];
            let carry = if term[t] || trunc[t] { 0.0 } else { next };
            out[t] = delta + g * l * carry;
            next = out[t];
        }
        out
    }

    #[test]
    fn hand_worked_two_steps() {
        // γ = 0.5, λ = 1, one env, T = 2, no episode end.
        // δ1 = 1 + 0.5·4 − 2 = 1 ; δ0 = 0 + 0.5·2 − 1 = 0 ; A0 = 0 + 0.5·1 = 0.5.
        let r = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let v = DMatrix::from_row_slice(2, 1, &[1.0, 2.0]);
        let nv = DMatrix::from_row_slice(2, 1, &[2.0, 4.0]);
        let z = DMatrix::zeros(2, 1);
        let (a, ret) = gae(
            GaeInput {
                rewards: &r,
                values: &v,
                next_values: &nv,
                terminated: &z,
                truncated: &z,
            },
            0.5,
            1.0,
        );
        assert_eq!(a.as_slice(), &[0.5, 1.0]);
        assert_eq!(ret.as_slice(), &[1.5, 3.0]);
    }

    #[test]
    fn truncation_bootstraps_termination_does_not() {
        // One step, r = 1, V = 0, V_next = 10, γ = 0.9: truncated → 1 + 9 = 10; terminated → 1.
        let r = DMatrix::from_element(1, 1, 1.0);
        let v = DMatrix::zeros(1, 1);
        let nv = DMatrix::from_element(1, 1, 10.0);
        let (one, zero) = (DMatrix::from_element(1, 1, 1.0), DMatrix::zeros(1, 1));
        let trunc = gae(
            GaeInput {
                rewards: &r,
                values: &v,
                next_values: &nv,
                terminated: &zero,
                truncated: &one,
            },
            0.9,
            0.95,
        );
        let term = gae(
            GaeInput {
                rewards: &r,
                values: &v,
                next_values: &nv,
                terminated: &one,
                truncated: &zero,
            },
            0.9,
            0.95,
        );
        assert!((trunc.0[0] - 10.0).abs() < 1e-12);
        assert_eq!(term.0[0], 1.0);
    }

    #[test]
    fn batched_equals_reference_loop() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (t_len, b) = (37, 6);
        let m = |rng: &mut rand_chacha::ChaCha8Rng| {
            DMatrix::from_fn(t_len, b, |_, _| rng.gen_range(-1.0..1.0))
        };
        let (r, v, nv) = (m(&mut rng), m(&mut rng), m(&mut rng));
        let term = DMatrix::from_fn(t_len, b, |_, _| f64::from(u8::from(rng.gen_bool(0.1))));
        let trunc = DMatrix::from_fn(t_len, b, |i, j| {
            f64::from(u8::from(term[(i, j)] == 0.0 && rng.gen_bool(0.05)))
        });
        let (adv, _) = gae(
            GaeInput {
                rewards: &r,
                values: &v,
                next_values: &nv,
                terminated: &term,
                truncated: &trunc,
            },
            0.99,
            0.95,
        );
        for j in 0..b {
            let col = |x: &DMatrix<f64>| x.column(j).iter().copied().collect::<Vec<_>>();
            let flags = |x: &DMatrix<f64>| x.column(j).iter().map(|v| *v > 0.5).collect::<Vec<_>>();
            let want = reference(
                &col(&r),
                &col(&v),
                &col(&nv),
                &flags(&term),
                &flags(&trunc),
                0.99,
                0.95,
            );
            for (a, w) in col(&adv).iter().zip(&want) {
                assert!((a - w).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn normalisation_gives_zero_mean_unit_std() {
        let mut a = vec![1.0, 2.0, 3.0, 4.0];
        normalize(&mut a);
        let mean: f64 = a.iter().sum::<f64>() / 4.0;
        let var: f64 = a.iter().map(|x| x * x).sum::<f64>() / 4.0;
        assert!(mean.abs() < 1e-12 && (var - 1.0).abs() < 1e-4);
    }
}
