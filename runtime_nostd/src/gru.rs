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

use crate::activation::Activation;
use crate::dense::{dense, dense_act_tiled, dense_row, Dense};

/// A GRU layer with `I` inputs and `H` hidden units, as two dense layers of
/// `G = 3H` outputs (gates r, z, n stacked in that order): `wi` maps the
/// input (`NI = I·G` tiled weights), `wh` the old state (`NH = H·G`).
#[derive(Debug, Clone, PartialEq)]
pub struct Gru<const I: usize, const H: usize, const G: usize, const NI: usize, const NH: usize> {
    /// `[W_ir; W_iz; W_in]` and `[b_ir; b_iz; b_in]`.
    pub wi: Dense<I, G, NI>,
    /// `[W_hr; W_hz; W_hn]` and `[b_hr; b_hz; b_hn]`.
    pub wh: Dense<H, G, NH>,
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

/// New value of hidden unit `j` from its six affine parts (`i_*` from the
/// input, `h_*` from the old state) and its old value `h_j`. The single
/// definition of the gate arithmetic.
#[inline(always)]
pub fn gru_combine(i_r: f32, h_r: f32, i_z: f32, h_z: f32, i_n: f32, h_n: f32, h_j: f32) -> f32 {
    // `apply_vector`: the branch-free forms where a loop over units vectorises.
    let r_j = Activation::Sigmoid.apply_vector(i_r + h_r);
    let z_j = Activation::Sigmoid.apply_vector(i_z + h_z);
    let n_j = Activation::Tanh.apply_vector(i_n + r_j * h_n);
    (1.0 - z_j) * n_j + z_j * h_j
}

/// New value of hidden unit `j` from the old state `h` (all units) and its
/// own old value `h_j`, one row at a time (the interpreter's form).
#[inline(always)]
pub fn gru_unit(
    r: GateRow<'_>,
    z: GateRow<'_>,
    n: GateRow<'_>,
    x: &[f32],
    h: &[f32],
    h_j: f32,
) -> f32 {
    gru_combine(
        dense_row(r.b_i, r.w_i, x),
        dense_row(r.b_h, r.w_h, h),
        dense_row(z.b_i, z.w_i, x),
        dense_row(z.b_h, z.w_h, h),
        dense_row(n.b_i, n.w_i, x),
        dense_row(n.b_h, n.w_h, h),
        h_j,
    )
}

/// One step for fixed sizes: `h ← GRU(x, h)`. The six affine maps are the
/// two blocked dense kernels (each output keeps its order, so the bits are
/// [`gru_unit`]'s), then one elementwise pass.
#[inline]
pub fn gru_step<
    const I: usize,
    const H: usize,
    const G: usize,
    const NI: usize,
    const NH: usize,
>(
    cell: &Gru<I, H, G, NI, NH>,
    x: &[f32; I],
    h: &mut [f32; H],
) {
    const {
        assert!(
            H > 0 && G == 3 * H,
            "a Gru<I, H, G, ..> has G = 3·H gate outputs"
        )
    };
    let mut gi = [0.0f32; G];
    dense(&cell.wi, x, &mut gi);
    let mut gh = [0.0f32; G];
    dense(&cell.wh, h, &mut gh);
    let mut ci = gi.chunks_exact(H);
    let mut ch = gh.chunks_exact(H);
    let (Some(ir), Some(iz), Some(inn), Some(hr), Some(hz), Some(hn)) = (
        ci.next(),
        ci.next(),
        ci.next(),
        ch.next(),
        ch.next(),
        ch.next(),
    ) else {
        return;
    };
    let parts = ir
        .iter()
        .zip(hr)
        .zip(iz.iter().zip(hz))
        .zip(inn.iter().zip(hn));
    for (h_j, (((i_r, h_r), (i_z, h_z)), (i_n, h_n))) in h.iter_mut().zip(parts) {
        *h_j = gru_combine(*i_r, *h_r, *i_z, *h_z, *i_n, *h_n, *h_j);
    }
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

/// Run-time-shaped form of [`gru_step`] on **tiled** weights (the
/// interpreter's): `wi` is `[W_ir; W_iz; W_in]` (`3H` outputs of `x.len()`
/// inputs) as [`crate::dense::tile`] writes it, `wh` likewise for `h`; `bi`,
/// `bh` are `3H` biases; `gates` is scratch of `6H`. Writes the new state
/// into `next`. The blocked kernels and the same elementwise pass as
/// [`gru_step`], so the same bits. Does nothing unless every length fits.
#[allow(clippy::too_many_arguments)]
pub fn gru_step_tiled(
    wi: &[f32],
    bi: &[f32],
    wh: &[f32],
    bh: &[f32],
    x: &[f32],
    h: &[f32],
    gates: &mut [f32],
    next: &mut [f32],
) {
    let hd = h.len();
    let g = 3 * hd;
    if hd == 0
        || next.len() != hd
        || gates.len() != 2 * g
        || bi.len() != g
        || bh.len() != g
        || wi.len() != g * x.len()
        || wh.len() != g * hd
    {
        return;
    }
    let (gi, gh) = gates.split_at_mut(g);
    dense_act_tiled(wi, bi, x, gi, Activation::Identity);
    dense_act_tiled(wh, bh, h, gh, Activation::Identity);
    let (ir, rest) = gi.split_at(hd);
    let (iz, inn) = rest.split_at(hd);
    let (hr, rest) = gh.split_at(hd);
    let (hz, hn) = rest.split_at(hd);
    for (j, out) in next.iter_mut().enumerate() {
        if let (Some(a), Some(b), Some(c), Some(d), Some(e), Some(f), Some(hj)) = (
            ir.get(j),
            hr.get(j),
            iz.get(j),
            hz.get(j),
            inn.get(j),
            hn.get(j),
            h.get(j),
        ) {
            *out = gru_combine(*a, *b, *c, *d, *e, *f, *hj);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::tile;
    use std::vec::Vec;

    /// A one-unit, one-input cell from `[(w_i, b_i, w_h, b_h)]` for r, z, n.
    fn cell1(g: [(f32, f32, f32, f32); 3]) -> Gru<1, 1, 3, 3, 3> {
        Gru {
            wi: Dense {
                w: g.map(|t| t.0),
                b: g.map(|t| t.1),
            },
            wh: Dense {
                w: g.map(|t| t.2),
                b: g.map(|t| t.3),
            },
        }
    }

    #[test]
    fn hand_worked_single_unit() {
        // x = 1, h = 0.5.
        // r = σ(1·1 + 0 + 0·0.5 + 0) = σ(1)
        // z = σ(0 + 0 + 0 + 0) = 0.5
        // n = tanh(2·1 + 0 + r·(2·0.5 + 0)) = tanh(2 + σ(1))
        // h' = 0.5·n + 0.5·0.5
        let cell = cell1([
            (1.0, 0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0, 0.0),
            (2.0, 0.0, 2.0, 0.0),
        ]);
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
        let cell = cell1([
            (0.0, -100.0, 0.0, 0.0),
            (0.0, 0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0, 5.0),
        ]);
        let mut h = [0.5];
        gru_step(&cell, &[0.0], &mut h);
        assert_eq!(h, [0.25]);
    }

    #[test]
    fn slice_form_matches_array_form() {
        // I = 3, H = 6: G = 18 outputs, blocks of 16 and 2, so a gate straddles blocks.
        const I: usize = 3;
        const H: usize = 6;
        let mut s = 0x2545_f491u32;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0
        };
        let wi: Vec<f32> = (0..3 * H * I).map(|_| next()).collect();
        let wh: Vec<f32> = (0..3 * H * H).map(|_| next()).collect();
        let bi: [f32; 3 * H] = core::array::from_fn(|_| next());
        let bh: [f32; 3 * H] = core::array::from_fn(|_| next());
        let mut twi = [0.0; 3 * H * I];
        tile(&wi, I, 3 * H, &mut twi);
        let mut twh = [0.0; 3 * H * H];
        tile(&wh, H, 3 * H, &mut twh);
        let cell: Gru<I, H, { 3 * H }, { 3 * H * I }, { 3 * H * H }> = Gru {
            wi: Dense { w: twi, b: bi },
            wh: Dense { w: twh, b: bh },
        };
        let x = [0.4, -1.3, 2.2];
        let mut h = [0.2, -0.6, 0.9, -0.1, 0.0, 0.5];
        let h0 = h;
        gru_step(&cell, &x, &mut h);
        let gate = |g: usize| GateSlices {
            w_i: &wi[g * H * I..(g + 1) * H * I],
            b_i: &bi[g * H..(g + 1) * H],
            w_h: &wh[g * H * H..(g + 1) * H * H],
            b_h: &bh[g * H..(g + 1) * H],
        };
        let mut next_h = [0.0; H];
        gru_step_slice(gate(0), gate(1), gate(2), &x, &h0, &mut next_h);
        assert_eq!(h.map(f32::to_bits), next_h.map(f32::to_bits));
        let mut tiled_h = [0.0; H];
        let mut gates = [0.0; 6 * H];
        gru_step_tiled(&twi, &bi, &twh, &bh, &x, &h0, &mut gates, &mut tiled_h);
        assert_eq!(h.map(f32::to_bits), tiled_h.map(f32::to_bits));
    }

    #[test]
    fn state_stays_in_unit_box() {
        let cell = cell1([
            (50.0, 3.0, -40.0, 1.0),
            (-30.0, 0.0, 20.0, -2.0),
            (100.0, -7.0, 60.0, 9.0),
        ]);
        let mut h = [1.0];
        for k in 0..1000 {
            gru_step(&cell, &[(k as f32 * 0.37).sin() * 1e3], &mut h);
            assert!((-1.0..=1.0).contains(&h[0]));
        }
    }
}
