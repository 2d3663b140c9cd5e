//! GRU cell in PyTorch's convention, run over whole sequences with backpropagation through time.
//!
//! Gate order r, z, n (docs/design.md, ONNX `linear_before_reset = 1`):
//! `r = σ(W_ir x + b_ir + W_hr h + b_hr)`, `z = σ(W_iz x + b_iz + W_hz h + b_hz)`,
//! `n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))`, `h' = (1 − z) ⊙ n + z ⊙ h`.
//!
//! Sequences are batches of `B` streams over `T` steps, flattened time-major
//! like a rollout: column `t·B + b` is stream `b` at step `t`. A stream's
//! state is zeroed before a step whose `reset` flag is set (an episode
//! start), which also cuts the gradient there; the state entering step 0 is
//! `h0`, taken as a constant (the state the behaviour policy had when the
//! rollout began).

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::dense;
use super::mlp::orthogonal;
use super::param::Param;
use gpo_export::network::Layer;

/// How a batch of columns forms sequences.
#[derive(Debug, Clone, PartialEq)]
pub struct Seq {
    /// Steps `T`.
    pub steps: usize,
    /// Streams `B`.
    pub width: usize,
    /// `[T·B]`: zero the state before this column's step.
    pub reset: Vec<bool>,
    /// `[H, B]`: the state entering step 0.
    pub h0: DMatrix<f64>,
}

/// The trainable cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gru {
    /// `[3H, I]`, row blocks r, z, n.
    pub w_ih: Param,
    /// `[3H, H]`.
    pub w_hh: Param,
    /// `[3H, 1]`.
    pub b_ih: Param,
    /// `[3H, 1]`.
    pub b_hh: Param,
}

/// What the backward pass needs, each `[·, T·B]`, in f32 (the passes'
/// arithmetic, see [`super::dense`]), with the weights they ran with.
#[derive(Debug, Clone)]
pub struct GruCache {
    w_ih: DMatrix<f32>,
    w_hh: DMatrix<f32>,
    x: DMatrix<f32>,
    /// The state entering each step, after its reset.
    h_prev: DMatrix<f32>,
    r: DMatrix<f32>,
    z: DMatrix<f32>,
    n: DMatrix<f32>,
    /// `W_hn h + b_hn`.
    gh_n: DMatrix<f32>,
    steps: usize,
    width: usize,
    reset: Vec<bool>,
}

/// `m` in f32.
fn f32s(m: &DMatrix<f64>) -> DMatrix<f32> {
    dense::to_f32_padded(m, m.nrows(), m.ncols())
}

/// `m` in f64.
fn f64s(m: &DMatrix<f32>) -> DMatrix<f64> {
    dense::top_rows_f64(m, m.nrows())
}

/// `a·bᵀ` for whole f32 matrices (a weight gradient).
fn times_t(a: &DMatrix<f32>, b: &DMatrix<f32>) -> DMatrix<f32> {
    let mut g = DMatrix::<f32>::zeros(a.nrows(), b.nrows());
    let cols = g.ncols();
    dense::gemm(
        &mut g.columns_mut(0, cols),
        &dense::cols(a, 0, a.ncols()),
        &dense::cols_t(b, 0, b.ncols()),
        0.0,
    );
    g
}

impl Gru {
    /// Orthogonal input and recurrent weights per gate block (as recurrent
    /// PPO implementations initialise), zero biases.
    pub fn new<R: Rng + ?Sized>(rng: &mut R, input: usize, hidden: usize) -> Self {
        let mut w_ih = DMatrix::zeros(3 * hidden, input);
        let mut w_hh = DMatrix::zeros(3 * hidden, hidden);
        for g in 0..3 {
            w_ih.rows_mut(g * hidden, hidden)
                .copy_from(&orthogonal(rng, hidden, input, 1.0));
            w_hh.rows_mut(g * hidden, hidden)
                .copy_from(&orthogonal(rng, hidden, hidden, 1.0));
        }
        Gru {
            w_ih: Param::new(w_ih),
            w_hh: Param::new(w_hh),
            b_ih: Param::new(DMatrix::zeros(3 * hidden, 1)),
            b_hh: Param::new(DMatrix::zeros(3 * hidden, 1)),
        }
    }

    /// Hidden size `H`.
    pub fn hidden(&self) -> usize {
        self.w_hh.value.ncols()
    }

    /// Input width `I`.
    pub fn input_dim(&self) -> usize {
        self.w_ih.value.ncols()
    }

    /// One step for `B` streams: `x` is `[I, B]`, `h` `[H, B]` is replaced by `h'`.
    pub fn step(&self, x: &DMatrix<f64>, h: &mut DMatrix<f64>) {
        let b = x.ncols();
        let seq = Seq {
            steps: 1,
            width: b,
            reset: vec![false; b],
            h0: std::mem::replace(h, DMatrix::zeros(0, 0)),
        };
        // Acting needs no backward pass: no cache.
        *h = self.run(x, &seq, false).0;
    }

    /// The states after every step, `[H, T·B]`, for inputs `x` (`[I, T·B]`).
    pub fn forward(&self, x: &DMatrix<f64>, seq: &Seq) -> (DMatrix<f64>, GruCache) {
        self.run(x, seq, true)
    }

    /// [`Gru::forward`]; without `keep` the cache's per-step matrices are
    /// left empty (acting needs no backward pass).
    fn run(&self, x: &DMatrix<f64>, seq: &Seq, keep: bool) -> (DMatrix<f64>, GruCache) {
        let (t_n, b) = (seq.steps, seq.width);
        let hd = self.hidden();
        let total = t_n * b;
        let (w_ih, w_hh) = (f32s(&self.w_ih.value), f32s(&self.w_hh.value));
        let b_ih: Vec<f32> = self.b_ih.value.iter().map(|v| *v as f32).collect();
        let b_hh: Vec<f32> = self.b_hh.value.iter().map(|v| *v as f32).collect();
        let x = f32s(x);
        // The input projections of all steps in one product.
        let mut gi_all = DMatrix::<f32>::zeros(3 * hd, total);
        dense::affine(
            &mut gi_all.columns_mut(0, total),
            &w_ih,
            &b_ih,
            &dense::cols(&x, 0, total),
        );
        let cached = if keep { total } else { 0 };
        let mut c = GruCache {
            w_ih,
            w_hh,
            x,
            h_prev: DMatrix::zeros(hd, cached),
            r: DMatrix::zeros(hd, cached),
            z: DMatrix::zeros(hd, cached),
            n: DMatrix::zeros(hd, cached),
            gh_n: DMatrix::zeros(hd, cached),
            steps: t_n,
            width: b,
            reset: seq.reset.clone(),
        };
        let mut hs = DMatrix::<f32>::zeros(hd, total);
        let mut h = f32s(&seq.h0);
        let mut gh = DMatrix::<f32>::zeros(3 * hd, b);
        for t in 0..t_n {
            let at = t * b;
            for j in 0..b {
                if seq.reset[at + j] {
                    h.column_mut(j).fill(0.0);
                }
            }
            dense::affine(
                &mut gh.columns_mut(0, b),
                &c.w_hh,
                &b_hh,
                &dense::cols(&h, 0, b),
            );
            for j in 0..b {
                let col = at + j;
                let gi = &gi_all.as_slice()[col * 3 * hd..(col + 1) * 3 * hd];
                let ghj = &gh.as_slice()[j * 3 * hd..(j + 1) * 3 * hd];
                let hp = &h.as_slice()[j * hd..(j + 1) * hd];
                let (gi_r, rest) = gi.split_at(hd);
                let (gi_z, gi_n) = rest.split_at(hd);
                let (gh_r, rest) = ghj.split_at(hd);
                let (gh_z, gh_n) = rest.split_at(hd);
                let range = col * hd..(col + 1) * hd;
                let out = &mut hs.as_mut_slice()[range.clone()];
                if !keep {
                    for i in 0..hd {
                        let r = gpo_runtime::activation::sigmoid_select(gi_r[i] + gh_r[i]);
                        let z = gpo_runtime::activation::sigmoid_select(gi_z[i] + gh_z[i]);
                        let n = gpo_runtime::activation::tanh_select(gi_n[i] + r * gh_n[i]);
                        out[i] = (1.0 - z) * n + z * hp[i];
                    }
                    continue;
                }
                let cr = &mut c.r.as_mut_slice()[range.clone()];
                let cz = &mut c.z.as_mut_slice()[range.clone()];
                let cn = &mut c.n.as_mut_slice()[range.clone()];
                let cg = &mut c.gh_n.as_mut_slice()[range.clone()];
                let ch = &mut c.h_prev.as_mut_slice()[range];
                for i in 0..hd {
                    let r = gpo_runtime::activation::sigmoid_select(gi_r[i] + gh_r[i]);
                    let z = gpo_runtime::activation::sigmoid_select(gi_z[i] + gh_z[i]);
                    let n = gpo_runtime::activation::tanh_select(gi_n[i] + r * gh_n[i]);
                    (cr[i], cz[i], cn[i], cg[i], ch[i]) = (r, z, n, gh_n[i], hp[i]);
                    out[i] = (1.0 - z) * n + z * hp[i];
                }
            }
            h.copy_from(&hs.columns(at, b));
        }
        (f64s(&hs), c)
    }

    /// Backpropagation through time: accumulates the parameter gradients for
    /// `dhs = ∂L/∂h_t` (`[H, T·B]`) and returns `∂L/∂x` (`[I, T·B]`). No
    /// gradient flows into `h0` or across a reset.
    pub fn backward(&mut self, c: &GruCache, dhs: &DMatrix<f64>) -> DMatrix<f64> {
        let (t_n, b) = (c.steps, c.width);
        let hd = self.hidden();
        let total = t_n * b;
        let dhs = f32s(dhs);
        // Gate pre-activation gradients of every step; the weight gradients
        // are one product each after the loop.
        let mut dgi_all = DMatrix::<f32>::zeros(3 * hd, total);
        let mut dgh_all = DMatrix::<f32>::zeros(3 * hd, total);
        let mut carry = DMatrix::<f32>::zeros(hd, b);
        let whh_t = dense::cols_t(&c.w_hh, 0, c.w_hh.ncols());
        let mut dh_prev = DMatrix::<f32>::zeros(hd, b);
        for t in (0..t_n).rev() {
            let at = t * b;
            for j in 0..b {
                let col = at + j;
                let gi = &mut dgi_all.as_mut_slice()[col * 3 * hd..(col + 1) * 3 * hd];
                let (gi_r, rest) = gi.split_at_mut(hd);
                let (gi_z, gi_n) = rest.split_at_mut(hd);
                let gh = &mut dgh_all.as_mut_slice()[col * 3 * hd..(col + 1) * 3 * hd];
                let (gh_r, rest) = gh.split_at_mut(hd);
                let (gh_z, gh_n) = rest.split_at_mut(hd);
                let dh = &mut dh_prev.as_mut_slice()[j * hd..(j + 1) * hd];
                let carry_j = &carry.as_slice()[j * hd..(j + 1) * hd];
                let range = col * hd..(col + 1) * hd;
                let d_out = &dhs.as_slice()[range.clone()];
                let r = &c.r.as_slice()[range.clone()];
                let z = &c.z.as_slice()[range.clone()];
                let n = &c.n.as_slice()[range.clone()];
                let ghn = &c.gh_n.as_slice()[range.clone()];
                let hp = &c.h_prev.as_slice()[range];
                for i in 0..hd {
                    let g = d_out[i] + carry_j[i];
                    let (rv, zv, nv) = (r[i], z[i], n[i]);
                    let dn = g * (1.0 - zv);
                    let dz = g * (hp[i] - nv);
                    dh[i] = g * zv;
                    let da_n = dn * (1.0 - nv * nv);
                    let da_r = da_n * ghn[i] * rv * (1.0 - rv);
                    let da_z = dz * zv * (1.0 - zv);
                    (gi_r[i], gi_z[i], gi_n[i]) = (da_r, da_z, da_n);
                    (gh_r[i], gh_z[i], gh_n[i]) = (da_r, da_z, da_n * rv);
                }
            }
            dense::gemm(
                &mut dh_prev.columns_mut(0, b),
                &whh_t,
                &dense::cols(&dgh_all, at, b),
                1.0,
            );
            for j in 0..b {
                if c.reset[at + j] {
                    dh_prev.column_mut(j).fill(0.0);
                }
            }
            std::mem::swap(&mut carry, &mut dh_prev);
        }
        dense::add_f32(&mut self.w_hh.grad, &times_t(&dgh_all, &c.h_prev));
        dense::add_row_sums(&mut self.b_hh.grad, &dgh_all);
        dense::add_f32(&mut self.w_ih.grad, &times_t(&dgi_all, &c.x));
        dense::add_row_sums(&mut self.b_ih.grad, &dgi_all);
        let mut dx = DMatrix::<f32>::zeros(c.w_ih.ncols(), total);
        dense::gemm(
            &mut dx.columns_mut(0, total),
            &dense::cols_t(&c.w_ih, 0, c.w_ih.ncols()),
            &dense::cols(&dgi_all, 0, total),
            0.0,
        );
        f64s(&dx)
    }

    /// Parameters in a fixed order: `W_ih, W_hh, b_ih, b_hh`.
    pub fn params_mut(&mut self) -> [&mut Param; 4] {
        [
            &mut self.w_ih,
            &mut self.w_hh,
            &mut self.b_ih,
            &mut self.b_hh,
        ]
    }

    /// Read-only, same order.
    pub fn params(&self) -> [&Param; 4] {
        [&self.w_ih, &self.w_hh, &self.b_ih, &self.b_hh]
    }

    /// The export layer, rounded to f32 once.
    pub fn to_layer(&self) -> Layer {
        let rows = |m: &DMatrix<f64>| -> Vec<Vec<f32>> {
            (0..m.nrows())
                .map(|r| (0..m.ncols()).map(|c| m[(r, c)] as f32).collect())
                .collect()
        };
        Layer::Gru {
            weight_ih: rows(&self.w_ih.value),
            weight_hh: rows(&self.w_hh.value),
            bias_ih: self.b_ih.value.iter().map(|v| *v as f32).collect(),
            bias_hh: self.b_hh.value.iter().map(|v| *v as f32).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn setup() -> (Gru, DMatrix<f64>, Seq, DMatrix<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut g = Gru::new(&mut rng, 3, 4);
        for p in g.params_mut() {
            p.value = p.value.map(|v| v + rng.gen_range(-0.4..0.4));
        }
        let (t, b) = (5, 3);
        let x = DMatrix::from_fn(3, t * b, |_, _| rng.gen_range(-1.5..1.5));
        // Stream 1 restarts at step 2, stream 2 at step 4.
        let mut reset = vec![false; t * b];
        reset[2 * b + 1] = true;
        reset[4 * b + 2] = true;
        let h0 = DMatrix::from_fn(4, b, |_, _| rng.gen_range(-0.9..0.9));
        let w = DMatrix::from_fn(4, t * b, |_, _| rng.gen_range(-1.0..1.0));
        (
            g,
            x,
            Seq {
                steps: t,
                width: b,
                reset,
                h0,
            },
            w,
        )
    }

    fn loss(g: &Gru, x: &DMatrix<f64>, seq: &Seq, w: &DMatrix<f64>) -> f64 {
        // L = Σ w ⊙ h²/2 + Σ w ⊙ h: weights every state of every step.
        let (hs, _) = g.forward(x, seq);
        hs.iter()
            .zip(w.iter())
            .map(|(h, w)| w * (0.5 * h * h + h))
            .sum()
    }

    #[test]
    fn bptt_matches_finite_differences() {
        let (mut g, x, seq, w) = setup();
        let (hs, cache) = g.forward(&x, &seq);
        let dhs = hs.zip_map(&w, |h, w| w * (h + 1.0));
        for p in g.params_mut() {
            p.zero_grad();
        }
        let dx = g.backward(&cache, &dhs);
        // The passes run in f32: a step well above their rounding, a
        // tolerance that still fails any wrong term by orders of magnitude.
        let eps = 1e-3;
        for pi in 0..4 {
            let len = g.params()[pi].len();
            for e in 0..len {
                let (mut plus, mut minus) = (g.clone(), g.clone());
                plus.params_mut()[pi].value[e] += eps;
                minus.params_mut()[pi].value[e] -= eps;
                let fd = (loss(&plus, &x, &seq, &w) - loss(&minus, &x, &seq, &w)) / (2.0 * eps);
                let an = g.params()[pi].grad[e];
                assert!(
                    (fd - an).abs() < 2e-3 * (1.0 + fd.abs()),
                    "param {pi}[{e}]: {fd} vs {an}"
                );
            }
        }
        for e in 0..x.len() {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[e] += eps;
            xm[e] -= eps;
            let fd = (loss(&g, &xp, &seq, &w) - loss(&g, &xm, &seq, &w)) / (2.0 * eps);
            assert!((fd - dx[e]).abs() < 2e-3 * (1.0 + fd.abs()), "input {e}");
        }
    }

    #[test]
    fn a_reset_cuts_the_past_and_sequences_equal_single_steps() {
        let (g, x, seq, _) = setup();
        let (hs, _) = g.forward(&x, &seq);
        let mut h = seq.h0.clone();
        for t in 0..seq.steps {
            for j in 0..seq.width {
                if seq.reset[t * seq.width + j] {
                    h.column_mut(j).fill(0.0);
                }
            }
            g.step(&x.columns(t * seq.width, seq.width).into_owned(), &mut h);
            assert!((hs.columns(t * seq.width, seq.width) - &h).abs().max() < 1e-6);
        }
        // Stream 1's states from step 2 on do not depend on its earlier inputs.
        let mut x2 = x.clone();
        x2.column_mut(1).fill(9.0);
        x2.column_mut(seq.width + 1).fill(-9.0);
        let (hs2, _) = g.forward(&x2, &seq);
        for t in 2..seq.steps {
            let c = t * seq.width + 1;
            assert_eq!(hs.column(c), hs2.column(c));
        }
        assert_ne!(hs.column(1), hs2.column(1));
    }

    #[test]
    fn matches_the_runtime_cell_within_f32_rounding() {
        let (g, x, _, _) = setup();
        let layer = g.to_layer();
        let network = gpo_export::network::Network {
            input_dim: 3,
            layers: vec![layer],
        };
        let mut state = vec![];
        let mut h = DMatrix::zeros(4, 1);
        for t in 0..4 {
            let xt = x.columns(t, 1).into_owned();
            g.step(&xt, &mut h);
            let got = gpo_export::reference::forward(&network.layers, xt.as_slice(), &mut state);
            for (a, b) in h.iter().zip(&got) {
                assert!((a - b).abs() < 1e-5, "step {t}: {a} vs {b}");
            }
        }
    }
}
