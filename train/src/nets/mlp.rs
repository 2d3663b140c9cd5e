//! Multi-layer perceptron: dense layers with one hidden activation, batched forward and backward.

use nalgebra::{DMatrix, DMatrixViewMut};
use rand::Rng;
use rand_distr_normal::standard_normal;
use serde::{Deserialize, Serialize};

use super::act::Act;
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

/// What the backward pass needs from the forward pass: each layer's input
/// and, for hidden layers, the activation's derivative at its pre-activation
/// (computed with the activation, so the backward pass needs no `exp`).
#[derive(Debug, Clone)]
pub struct MlpCache {
    inputs: Vec<DMatrix<f64>>,
    dact: Vec<DMatrix<f64>>,
}

/// Batches at least this wide are split in two halves that run on two rayon
/// workers. The split depends on the batch width only, never on the number
/// of threads, so results are identical for any pool size.
const SPLIT_COLS: usize = 256;

/// Runs `f(first_column, block)` on `m` as one block, or, when it has at
/// least `SPLIT_COLS` columns, on its two halves in parallel.
fn in_halves(m: &mut DMatrix<f64>, f: impl Fn(usize, &mut DMatrixViewMut<'_, f64>) + Sync) {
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

/// `z = W·x + b` into `z`'s columns `[at, at + width)`.
fn affine(
    z: &mut DMatrixViewMut<'_, f64>,
    w: &DMatrix<f64>,
    b: &DMatrix<f64>,
    x: &DMatrix<f64>,
    at: usize,
) {
    let width = z.ncols();
    z.gemm(1.0, w, &x.columns(at, width), 0.0);
    for mut col in z.column_iter_mut() {
        col += b.column(0);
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

    /// Forward pass keeping what [`Mlp::backward`] needs. `x` is `[in, B]`.
    pub fn forward(&self, x: &DMatrix<f64>) -> (DMatrix<f64>, MlpCache) {
        let n = self.weights.len();
        let mut inputs = Vec::with_capacity(n);
        let mut dact = Vec::with_capacity(n);
        let mut cur = x.clone();
        for (l, (w, b)) in self.weights.iter().zip(&self.biases).enumerate() {
            let cols = cur.ncols();
            let mut z = DMatrix::zeros(w.value.nrows(), cols);
            if self.activated(l, n) {
                let mut d = DMatrix::zeros(w.value.nrows(), cols);
                let act = self.act;
                let rows = z.nrows();
                let run = |zs: &mut [f64], ds: &mut [f64], at: usize| {
                    let mut view = DMatrixViewMut::from_slice(zs, rows, zs.len() / rows.max(1));
                    affine(&mut view, &w.value, &b.value, &cur, at);
                    act.apply_with_derivative(zs, ds);
                };
                if cols >= SPLIT_COLS {
                    let h = cols / 2;
                    let (za, zb) = z.as_mut_slice().split_at_mut(h * rows);
                    let (da, db) = d.as_mut_slice().split_at_mut(h * rows);
                    rayon::join(|| run(za, da, 0), || run(zb, db, h));
                } else {
                    run(z.as_mut_slice(), d.as_mut_slice(), 0);
                }
                dact.push(d);
            } else {
                in_halves(&mut z, |at, block| {
                    affine(block, &w.value, &b.value, &cur, at)
                });
            }
            inputs.push(cur);
            cur = z;
        }
        (cur, MlpCache { inputs, dact })
    }

    /// Forward pass without a cache (acting, evaluation).
    pub fn predict(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        let n = self.weights.len();
        let mut cur = x.clone();
        for (l, (w, b)) in self.weights.iter().zip(&self.biases).enumerate() {
            let act = self.act;
            let mut z = DMatrix::zeros(w.value.nrows(), cur.ncols());
            in_halves(&mut z, |at, block| {
                affine(block, &w.value, &b.value, &cur, at);
                if self.activated(l, n) {
                    block.apply(|v| *v = act.f(*v));
                }
            });
            cur = z;
        }
        cur
    }

    /// Backward pass: accumulates `∂L/∂W`, `∂L/∂b` given `dy = ∂L/∂y`
    /// (`[out, B]`) and returns `∂L/∂x` (`[in, B]`).
    pub fn backward(&mut self, cache: &MlpCache, dy: &DMatrix<f64>) -> DMatrix<f64> {
        let n = self.weights.len();
        let mut d = dy.clone();
        for l in (0..n).rev() {
            if self.activated(l, n) {
                d.component_mul_assign(&cache.dact[l]);
            }
            let input = &cache.inputs[l];
            let wt = self.weights[l].value.transpose();
            // Per half: its share of ∂L/∂W (summed below, first half first).
            let gws = halves(d.ncols(), |at, len| {
                d.columns(at, len) * input.columns(at, len).transpose()
            });
            let mut dx = DMatrix::zeros(wt.nrows(), d.ncols());
            in_halves(&mut dx, |at, block| {
                block.gemm(1.0, &wt, &d.columns(at, block.ncols()), 0.0);
            });
            self.biases[l].grad += d.column_sum();
            for gw in gws {
                self.weights[l].grad += gw;
            }
            d = dx;
        }
        d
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
        let acts = [
            Act::Relu,
            Act::LeakyRelu { alpha: 0.05 },
            Act::Tanh,
            Act::Sigmoid,
            Act::Silu,
            Act::Elu { alpha: 1.0 },
            Act::Identity,
        ];
        for act in acts {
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
            let h = 1e-6;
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
                        (fd - analytic[k]).abs() < 1e-5 * (1.0 + fd.abs()),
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
                assert!(
                    (fd - dx[e]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "{act:?} input {e}"
                );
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
            assert!((y.column(c) - yc.column(0)).abs().max() < 1e-14);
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
