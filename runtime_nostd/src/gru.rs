//! GRU cell in PyTorch's convention (ONNX `linear_before_reset = 1`), gate order r, z, n.
//!
//! ```text
//! r  = σ(W_ir x + b_ir + W_hr h + b_hr)
//! z  = σ(W_iz x + b_iz + W_hz h + b_hz)
//! n  = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
//! h' = (1 − z) ⊙ n + z ⊙ h
//! ```
//! Each `W x + b` is one [`dense_row`] (bias first, index order); the two
//! halves of a gate are added after both are complete. Since `σ ∈ [0, 1]` and
//! `tanh ∈ [−1, 1]`, a state that starts in `[−1, 1]^H` stays there.

use crate::activation::{sigmoid, tanh};
use crate::dense::dense_row;

/// One gate's weights: input part `[H][I]` and recurrent part `[H][H]`.
#[derive(Debug, Clone, PartialEq)]
pub struct GruGate<const I: usize, const H: usize> {
    /// `W_i·`, `[H][I]`.
    pub w_i: [[f32; I]; H],
    /// `b_i·`, `[H]`.
    pub b_i: [f32; H],
    /// `W_h·`, `[H][H]`.
    pub w_h: [[f32; H]; H],
    /// `b_h·`, `[H]`.
    pub b_h: [f32; H],
}

/// A GRU layer with `I` inputs and `H` hidden units.
#[derive(Debug, Clone, PartialEq)]
pub struct Gru<const I: usize, const H: usize> {
    /// Reset gate.
    pub r: GruGate<I, H>,
    /// Update gate.
    pub z: GruGate<I, H>,
    /// Candidate ("new") gate.
    pub n: GruGate<I, H>,
}

/// The rows of one gate that produce hidden unit `j`.
#[derive(Debug, Clone, Copy)]
pub struct GateRow<'a> {
    /// `W_i·[j]`, length `I`.
    pub w_i: &'a [f32],
    /// `b_i·[j]`.
    pub b_i: f32,
    /// `W_h·[j]`, length `H`.
    pub w_h: &'a [f32],
    /// `b_h·[j]`.
    pub b_h: f32,
}

/// New value of hidden unit `j` from the old state `h` (all units) and its
/// own old value `h_j`. The single definition of GRU arithmetic.
#[inline(always)]
pub fn gru_unit(
    r: GateRow<'_>,
    z: GateRow<'_>,
    n: GateRow<'_>,
    x: &[f32],
    h: &[f32],
    h_j: f32,
) -> f32 {
    let r_j = sigmoid(dense_row(r.b_i, r.w_i, x) + dense_row(r.b_h, r.w_h, h));
    let z_j = sigmoid(dense_row(z.b_i, z.w_i, x) + dense_row(z.b_h, z.w_h, h));
    let n_j = tanh(dense_row(n.b_i, n.w_i, x) + r_j * dense_row(n.b_h, n.w_h, h));
    (1.0 - z_j) * n_j + z_j * h_j
}

/// One step for fixed sizes: `h ← GRU(x, h)`.
#[inline]
pub fn gru_step<const I: usize, const H: usize>(cell: &Gru<I, H>, x: &[f32; I], h: &mut [f32; H]) {
    let mut next = [0.0f32; H];
    let rows = cell
        .r
        .w_i
        .iter()
        .zip(&cell.r.b_i)
        .zip(cell.r.w_h.iter().zip(&cell.r.b_h))
        .zip(
            cell.z
                .w_i
                .iter()
                .zip(&cell.z.b_i)
                .zip(cell.z.w_h.iter().zip(&cell.z.b_h)),
        )
        .zip(
            cell.n
                .w_i
                .iter()
                .zip(&cell.n.b_i)
                .zip(cell.n.w_h.iter().zip(&cell.n.b_h)),
        );
    for ((out, h_j), (((r_i, r_h), (z_i, z_h)), (n_i, n_h))) in
        next.iter_mut().zip(h.iter()).zip(rows)
    {
        *out = gru_unit(
            GateRow {
                w_i: r_i.0,
                b_i: *r_i.1,
                w_h: r_h.0,
                b_h: *r_h.1,
            },
            GateRow {
                w_i: z_i.0,
                b_i: *z_i.1,
                w_h: z_h.0,
                b_h: *z_h.1,
            },
            GateRow {
                w_i: n_i.0,
                b_i: *n_i.1,
                w_h: n_h.0,
                b_h: *n_h.1,
            },
            x,
            h,
            *h_j,
        );
    }
    *h = next;
}

/// One gate of a GRU with run-time shape: `w_i` row-major `[H][I]`, `w_h`
/// row-major `[H][H]`.
#[derive(Debug, Clone, Copy)]
pub struct GateSlices<'a> {
    /// `W_i·`, `H·I` values.
    pub w_i: &'a [f32],
    /// `b_i·`, `H` values.
    pub b_i: &'a [f32],
    /// `W_h·`, `H·H` values.
    pub w_h: &'a [f32],
    /// `b_h·`, `H` values.
    pub b_h: &'a [f32],
}

impl<'a> GateSlices<'a> {
    fn row(&self, j: usize, in_dim: usize, hidden: usize) -> Option<GateRow<'a>> {
        Some(GateRow {
            w_i: self.w_i.get(j * in_dim..(j + 1) * in_dim)?,
            b_i: *self.b_i.get(j)?,
            w_h: self.w_h.get(j * hidden..(j + 1) * hidden)?,
            b_h: *self.b_h.get(j)?,
        })
    }
}

/// Slice form of [`gru_step`] for the host interpreter: reads `h`, writes the
/// new state into `next` (same length). Units whose rows are missing (a
/// shape the caller failed to validate) are left untouched rather than
/// panicking.
pub fn gru_step_slice(
    r: GateSlices<'_>,
    z: GateSlices<'_>,
    n: GateSlices<'_>,
    x: &[f32],
    h: &[f32],
    next: &mut [f32],
) {
    let hidden = h.len();
    for (j, (out, h_j)) in next.iter_mut().zip(h).enumerate() {
        if let (Some(rr), Some(zr), Some(nr)) = (
            r.row(j, x.len(), hidden),
            z.row(j, x.len(), hidden),
            n.row(j, x.len(), hidden),
        ) {
            *out = gru_unit(rr, zr, nr, x, h, *h_j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate(wi: f32, bi: f32, wh: f32, bh: f32) -> GruGate<1, 1> {
        GruGate {
            w_i: [[wi]],
            b_i: [bi],
            w_h: [[wh]],
            b_h: [bh],
        }
    }

    #[test]
    fn hand_worked_single_unit() {
        // x = 1, h = 0.5.
        // r = σ(1·1 + 0 + 0·0.5 + 0) = σ(1)
        // z = σ(0 + 0 + 0 + 0) = 0.5
        // n = tanh(2·1 + 0 + r·(2·0.5 + 0)) = tanh(2 + σ(1))
        // h' = 0.5·n + 0.5·0.5
        let cell = Gru {
            r: gate(1.0, 0.0, 0.0, 0.0),
            z: gate(0.0, 0.0, 0.0, 0.0),
            n: gate(2.0, 0.0, 2.0, 0.0),
        };
        let mut h = [0.5];
        gru_step(&cell, &[1.0], &mut h);
        let r = 1.0 / (1.0 + (-1.0f64).exp());
        let want = 0.5 * (2.0 + r).tanh() + 0.25;
        assert!((f64::from(h[0]) - want).abs() < 1e-6, "{} vs {want}", h[0]);
    }

    #[test]
    fn uses_linear_before_reset() {
        // With b_hn ≠ 0 the PyTorch form multiplies r into (W_hn h + b_hn):
        // r = σ(−100) = 0 removes b_hn entirely, so n = tanh(0) and h' = 0.5·0 + 0.5·h.
        let cell = Gru {
            r: gate(0.0, -100.0, 0.0, 0.0),
            z: gate(0.0, 0.0, 0.0, 0.0),
            n: gate(0.0, 0.0, 0.0, 5.0),
        };
        let mut h = [0.5];
        gru_step(&cell, &[0.0], &mut h);
        assert_eq!(h, [0.25]);
    }

    #[test]
    fn slice_form_matches_array_form() {
        let g = |s: f32| GruGate {
            w_i: [[0.3 * s, -0.2], [0.1, 0.5 * s]],
            b_i: [0.01, -0.02],
            w_h: [[0.7, -0.4 * s], [0.2 * s, 0.9]],
            b_h: [0.05, 0.03 * s],
        };
        let cell = Gru {
            r: g(1.0),
            z: g(-0.5),
            n: g(2.0),
        };
        let x = [0.4, -1.3];
        let mut h = [0.2, -0.6];
        let h0 = h;
        gru_step(&cell, &x, &mut h);
        let flat =
            |a: &[[f32; 2]; 2]| -> std::vec::Vec<f32> { a.iter().flatten().copied().collect() };
        let owned: std::vec::Vec<_> = [&cell.r, &cell.z, &cell.n]
            .iter()
            .map(|g| (flat(&g.w_i), g.b_i, flat(&g.w_h), g.b_h))
            .collect();
        let sl: std::vec::Vec<GateSlices<'_>> = owned
            .iter()
            .map(|(wi, bi, wh, bh)| GateSlices {
                w_i: wi,
                b_i: bi,
                w_h: wh,
                b_h: bh,
            })
            .collect();
        let mut next = [0.0; 2];
        gru_step_slice(sl[0], sl[1], sl[2], &x, &h0, &mut next);
        assert_eq!(h.map(f32::to_bits), next.map(f32::to_bits));
    }

    #[test]
    fn state_stays_in_unit_box() {
        let cell = Gru {
            r: gate(50.0, 3.0, -40.0, 1.0),
            z: gate(-30.0, 0.0, 20.0, -2.0),
            n: gate(100.0, -7.0, 60.0, 9.0),
        };
        let mut h = [1.0];
        for k in 0..1000 {
            gru_step(&cell, &[(k as f32 * 0.37).sin() * 1e3], &mut h);
            assert!((-1.0..=1.0).contains(&h[0]));
        }
    }
}
