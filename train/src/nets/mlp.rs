//! Multi-layer perceptron: dense layers with one hidden activation, batched forward and backward.

use nalgebra::{DMatrix, DMatrixViewMut};
use rand::Rng;
use rand_distr_normal::standard_normal;
use serde::{Deserialize, Serialize};

use super::act::Act;
use super::dense;
use super::param::Param;
use gpo_export::network::{Layer, Network};

/// Samples from N(0, 1) with Box–Muller (keeps the dependency list short
/// and the stream identical on every platform).
pub(crate) mod rand_distr_normal {
    use rand::Rng;

    /// One standard normal draw.
    pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
        // u1 ∈ (0, 1] so the log is finite.
        let u1: f64 = 1.0 - rng.gen::<f64>();
        let u2: f64 = rng.gen();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// `y = act(… act(W₀x + b₀) …)`, with no activation after the last layer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    /// Input width.
    pub input_dim: usize,
    /// Weights `[out, in]` per layer.
    pub weights: Vec<Param>,
    /// Biases `[out, 1]` per layer.
    pub biases: Vec<Param>,
    /// Activation after every layer but the last.
    pub act: Act,
    /// Also apply the activation after the last layer (an encoder feeding a GRU).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub act_out: bool,
}

/// What the backward pass needs from the forward pass, in f32: the
/// weights it ran with, each layer's input and, for activated layers, the
/// activation's derivative at its pre-activation (computed with the
/// activation, so the backward pass needs no transcendental).
#[derive(Debug, Clone)]
pub struct MlpCache {
    weights: Vec<DMatrix<f32>>,
    inputs: Vec<DMatrix<f32>>,
    dact: Vec<DMatrix<f32>>,
}

/// Batches at least this wide are split in two halves that run on two rayon
/// workers. The split depends on the batch width only, never on the number
/// of threads, so results are identical for any pool size.
const SPLIT_COLS: usize = 256;

/// Runs `f(first_column, block)` on `m` as one block, or, when it has at
/// least `SPLIT_COLS` columns, on its two halves in parallel.
fn in_halves(m: &mut DMatrix<f32>, f: impl Fn(usize, &mut DMatrixViewMut<'_, f32>) + Sync) {
    let n = m.ncols();
    if n >= SPLIT_COLS {
        let h = n / 2;
        let (mut a, mut b) = m.columns_range_pair_mut(0..h, h..n);
        rayon::join(|| f(0, &mut a), || f(h, &mut b));
    } else {
        let mut all = m.columns_mut(0, n);
        f(0, &mut all);
    }
}

/// `f(first_column, width)` for the halves (see [`in_halves`]), results in order.
fn halves<T: Send>(n: usize, f: impl Fn(usize, usize) -> T + Sync) -> Vec<T> {
    if n >= SPLIT_COLS {
        let h = n / 2;
        let (a, b) = rayon::join(|| f(0, h), || f(h, n - h));
        vec![a, b]
    } else {
        vec![f(0, n)]
    }
}

/// An orthogonal `[rows, cols]` matrix scaled by `gain` (Saxe et al.): the QR
/// factor of a Gaussian matrix, with the sign fix that makes it uniform.
pub fn orthogonal<R: Rng + ?Sized>(
    rng: &mut R,
    rows: usize,
    cols: usize,
    gain: f64,
) -> DMatrix<f64> {
    let (big, small) = (rows.max(cols), rows.min(cols));
    let g = DMatrix::from_fn(big, small, |_, _| standard_normal(rng));
    let qr = g.qr();
    let mut q = qr.q();
    let r = qr.r();
    for j in 0..small {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    let q = if rows >= cols { q } else { q.transpose() };
    q * gain
}

impl Mlp {
    /// Orthogonal weights (gain from the activation, `out_gain` for the last
    /// layer: small for policy heads, 1 for values) and zero biases.
    pub fn new<R: Rng + ?Sized>(
        rng: &mut R,
        input_dim: usize,
        hidden: &[usize],
        output_dim: usize,
        act: Act,
        out_gain: f64,
    ) -> Self {
        let dims: Vec<usize> = std::iter::once(input_dim)
            .chain(hidden.iter().copied())
            .chain([output_dim])
            .collect();
        let n = dims.len() - 1;
        let mut weights = Vec::with_capacity(n);
        let mut biases = Vec::with_capacity(n);
        for (l, pair) in dims.windows(2).enumerate() {
            let gain = if l + 1 == n { out_gain } else { act.gain() };
            weights.push(Param::new(orthogonal(rng, pair[1], pair[0], gain)));
            biases.push(Param::new(DMatrix::zeros(pair[1], 1)));
        }
        Mlp {
            input_dim,
            weights,
            biases,
            act,
            act_out: false,
        }
    }

    /// Whether layer `l` of `n` is followed by the activation.
    fn activated(&self, l: usize, n: usize) -> bool {
        l + 1 < n || self.act_out
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.biases
            .last()
            .map_or(self.input_dim, |b| b.value.nrows())
    }

    /// The f32 weights and biases the passes run with, every width padded
    /// to [`dense::MIN_WIDTH`].
    fn weights_f32(&self) -> (Vec<DMatrix<f32>>, Vec<Vec<f32>>) {
        let weights = self
            .weights
            .iter()
            .map(|w| {
                let (r, c) = w.value.shape();
                dense::to_f32_padded(&w.value, dense::padded(r), dense::padded(c))
            })
            .collect();
        let biases = self
            .biases
            .iter()
            .map(|b| {
                let mut v: Vec<f32> = b.value.iter().map(|v| *v as f32).collect();
                v.resize(dense::padded(v.len()), 0.0);
                v
            })
            .collect();
        (weights, biases)
    }

    /// Forward pass keeping what [`Mlp::backward`] needs. `x` is `[in, B]`;
    /// the arithmetic is f32 (see [`dense`]).
    pub fn forward(&self, x: &DMatrix<f64>) -> (DMatrix<f64>, MlpCache) {
        let n = self.weights.len();
        let (weights, biases) = self.weights_f32();
        let mut inputs = Vec::with_capacity(n);
        let mut dact = Vec::with_capacity(n);
        let mut cur = dense::to_f32_padded(x, dense::padded(x.nrows()), x.ncols());
        for (l, (w, b)) in weights.iter().zip(&biases).enumerate() {
            let cols = cur.ncols();
            let mut z = DMatrix::<f32>::zeros(w.nrows(), cols);
            let act = self.activated(l, n).then_some(self.act);
            let mut d = act.map(|_| DMatrix::<f32>::zeros(w.nrows(), cols));
            let rows = w.nrows();
            let run = |zs: &mut [f32], ds: Option<&mut [f32]>, at: usize| {
                let width = zs.len() / rows.max(1);
                let mut view = DMatrixViewMut::from_slice(zs, rows, width);
                dense::affine(&mut view, w, b, &dense::cols(&cur, at, width));
                if let Some(act) = act {
                    dense::activate(act, zs, ds);
                }
            };
            let ds = d.as_mut().map(|d| d.as_mut_slice());
            if cols >= SPLIT_COLS {
                let h = cols / 2;
                let (za, zb) = z.as_mut_slice().split_at_mut(h * rows);
                let (da, db) = match ds {
                    Some(ds) => {
                        let (a, b) = ds.split_at_mut(h * rows);
                        (Some(a), Some(b))
                    }
                    None => (None, None),
                };
                rayon::join(|| run(za, da, 0), || run(zb, db, h));
            } else {
                run(z.as_mut_slice(), ds, 0);
            }
            dact.extend(d);
            inputs.push(cur);
            cur = z;
        }
        (
            dense::top_rows_f64(&cur, self.output_dim()),
            MlpCache {
                weights,
                inputs,
                dact,
            },
        )
    }

    /// Forward pass without a cache (acting, evaluation), the same f32
    /// arithmetic as [`Mlp::forward`].
    pub fn predict(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        let n = self.weights.len();
        let (weights, biases) = self.weights_f32();
        let mut cur = dense::to_f32_padded(x, dense::padded(x.nrows()), x.ncols());
        for (l, (w, b)) in weights.iter().zip(&biases).enumerate() {
            let act = self.activated(l, n).then_some(self.act);
            let mut z = DMatrix::<f32>::zeros(w.nrows(), cur.ncols());
            in_halves(&mut z, |at, block| {
                dense::affine(block, w, b, &dense::cols(&cur, at, block.ncols()));
                if let Some(act) = act {
                    // A column of a column-major matrix is contiguous.
                    for mut col in block.column_iter_mut() {
                        dense::activate(act, col.as_mut_slice(), None);
                    }
                }
            });
            cur = z;
        }
        dense::top_rows_f64(&cur, self.output_dim())
    }

    /// Backward pass: accumulates `∂L/∂W`, `∂L/∂b` given `dy = ∂L/∂y`
    /// (`[out, B]`) and returns `∂L/∂x` (`[in, B]`).
    pub fn backward(&mut self, cache: &MlpCache, dy: &DMatrix<f64>) -> DMatrix<f64> {
        let n = self.weights.len();
        let mut d = dense::to_f32_padded(dy, dense::padded(dy.nrows()), dy.ncols());
        let mut k = cache.dact.len();
        for l in (0..n).rev() {
            if self.activated(l, n) {
                k -= 1;
                d.component_mul_assign(&cache.dact[k]);
            }
            let input = &cache.inputs[l];
            let w = &cache.weights[l];
            // Per half: its share of ∂L/∂W (summed below, first half first).
            let gws = halves(d.ncols(), |at, len| {
                let mut gw = DMatrix::<f32>::zeros(w.nrows(), w.ncols());
                dense::gemm(
                    &mut gw.columns_mut(0, w.ncols()),
                    &dense::cols(&d, at, len),
                    &dense::cols_t(input, at, len),
                    0.0,
                );
                gw
            });
            let wt = dense::cols_t(w, 0, w.ncols());
            let mut dx = DMatrix::<f32>::zeros(w.ncols(), d.ncols());
            in_halves(&mut dx, |at, block| {
                dense::gemm(block, &wt, &dense::cols(&d, at, block.ncols()), 0.0);
            });
            dense::add_row_sums(&mut self.biases[l].grad, &d);
            for gw in &gws {
                dense::add_f32(&mut self.weights[l].grad, gw);
            }
            d = dx;
        }
        dense::top_rows_f64(&d, self.input_dim)
    }

    /// Zeroes all gradients.
    pub fn zero_grad(&mut self) {
        self.params_mut().for_each(Param::zero_grad);
    }

    /// Parameters in a fixed order: `W₀, b₀, W₁, b₁, …`.
    pub fn params_mut(&mut self) -> impl Iterator<Item = &mut Param> {
        self.weights
            .iter_mut()
            .zip(self.biases.iter_mut())
            .flat_map(|(w, b)| [w, b])
    }

    /// Parameters in the same order, read-only.
    pub fn params(&self) -> impl Iterator<Item = &Param> {
        self.weights
            .iter()
            .zip(self.biases.iter())
            .flat_map(|(w, b)| [w, b])
    }

    /// The export description, weights rounded to f32 once.
    pub fn to_network(&self) -> Network {
        let n = self.weights.len();
        let mut layers = Vec::with_capacity(2 * n);
        for (l, (w, b)) in self.weights.iter().zip(&self.biases).enumerate() {
            let w = &w.value;
            layers.push(Layer::Dense {
                weight: (0..w.nrows())
                    .map(|r| (0..w.ncols()).map(|c| w[(r, c)] as f32).collect())
                    .collect(),
                bias: b.value.iter().map(|v| *v as f32).collect(),
            });
            if self.activated(l, n) {
                layers.extend(self.act.to_layer());
            }
        }
        Network {
            input_dim: self.input_dim,
            layers,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn loss(net: &Mlp, x: &DMatrix<f64>, t: &DMatrix<f64>) -> f64 {
        // L = ½ Σ (y − t)² · w, with per-element weights to exercise every entry.
        let y = net.predict(x);
        y.iter()
            .zip(t.iter())
            .enumerate()
            .map(|(k, (y, t))| 0.5 * (y - t).powi(2) * (1.0 + 0.1 * k as f64))
            .sum()
    }

    #[test]
    fn gradients_match_finite_differences_for_every_activation() {
        for act in super::super::act::EVERY {
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let mut net = Mlp::new(&mut rng, 3, &[5, 4], 2, act, 1.0);
            for b in &mut net.biases {
                b.value = b.value.map(|_| rng.gen_range(-0.5..0.5));
            }
            let x = DMatrix::from_fn(3, 6, |_, _| rng.gen_range(-1.5..1.5));
            let t = DMatrix::from_fn(2, 6, |_, _| rng.gen_range(-1.0..1.0));
            let (y, cache) = net.forward(&x);
            let dy = DMatrix::from_fn(2, 6, |r, c| {
                (y[(r, c)] - t[(r, c)]) * (1.0 + 0.1 * (c * 2 + r) as f64)
            });
            net.zero_grad();
            let dx = net.backward(&cache, &dy);
            // The passes run in f32: a step well above its rounding, a
            // tolerance that still fails any wrong term by orders of magnitude.
            let h = 1e-3;
            let tol = |fd: f64| 2e-3 * (1.0 + fd.abs());
            // Parameters.
            let analytic: Vec<f64> = net
                .params()
                .flat_map(|p| p.grad.iter().copied().collect::<Vec<_>>())
                .collect();
            let mut k = 0;
            for pi in 0..2 * net.weights.len() {
                let len = net.params().nth(pi).map_or(0, Param::len);
                for e in 0..len {
                    let mut plus = net.clone();
                    plus.params_mut().nth(pi).unwrap().value[e] += h;
                    let mut minus = net.clone();
                    minus.params_mut().nth(pi).unwrap().value[e] -= h;
                    let fd = (loss(&plus, &x, &t) - loss(&minus, &x, &t)) / (2.0 * h);
                    assert!(
                        (fd - analytic[k]).abs() < tol(fd),
                        "{act:?} param {pi}[{e}]: {fd} vs {}",
                        analytic[k]
                    );
                    k += 1;
                }
            }
            // Inputs.
            for e in 0..x.len() {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[e] += h;
                xm[e] -= h;
                let fd = (loss(&net, &xp, &t) - loss(&net, &xm, &t)) / (2.0 * h);
                assert!((fd - dx[e]).abs() < tol(fd), "{act:?} input {e}");
            }
        }
    }

    #[test]
    fn orthogonal_init_is_orthogonal() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for (r, c) in [(8, 8), (16, 4), (4, 16)] {
            let q = orthogonal(&mut rng, r, c, 1.0);
            let g = if r >= c {
                q.transpose() * &q
            } else {
                &q * q.transpose()
            };
            let eye = DMatrix::<f64>::identity(r.min(c), r.min(c));
            assert!((g - eye).abs().max() < 1e-12);
        }
    }

    #[test]
    fn batched_forward_equals_per_sample_forward() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let net = Mlp::new(&mut rng, 4, &[8], 3, Act::Tanh, 1.0);
        let x = DMatrix::from_fn(4, 5, |_, _| rng.gen_range(-1.0..1.0));
        let y = net.predict(&x);
        for c in 0..5 {
            let yc = net.predict(&x.columns(c, 1).into_owned());
            assert!((y.column(c) - yc.column(0)).abs().max() < 1e-6);
        }
    }

    #[test]
    fn export_network_matches_within_f32_rounding() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let net = Mlp::new(&mut rng, 3, &[16, 16], 2, Act::Silu, 1.0);
        let network = net.to_network();
        assert_eq!(network.check("layers"), Ok(2));
        let x = DMatrix::from_fn(3, 1, |_, _| rng.gen_range(-1.0..1.0));
        let want = net.predict(&x);
        let got = gpo_export::reference::forward(&network.layers, x.as_slice(), &mut vec![]);
        for (a, b) in want.iter().zip(&got) {
            assert!((a - b).abs() < 1e-5);
        }
    }
}
