//! A recurrent network: MLP encoder (activated output), one GRU, MLP head — the POPGym learner's shape.
//!
//! `y_t = head(gru(encoder(x_t), h_{t−1}))`. The paper's POPGym runs use a
//! 128→256 LeakyReLU encoder, GRU 256 and 128-128 heads; the defaults here
//! are smaller (see `config`). Columns are time-major sequences ([`Seq`]).

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::act::Act;
use super::gru::{Gru, GruCache, Seq};
use super::mlp::{Mlp, MlpCache};
use super::param::Param;
use gpo_export::network::Network;

/// Encoder → GRU → head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecurrentNet {
    /// `[in] → [E]`, the activation after every layer (at least one layer,
    /// so the export can fold the normaliser into it).
    pub encoder: Mlp,
    /// `[E] → [H]`.
    pub gru: Gru,
    /// `[H] → [out]`, no activation after the last layer.
    pub head: Mlp,
}

/// Forward-pass state for [`RecurrentNet::backward`].
#[derive(Debug, Clone)]
pub struct RecurrentCache {
    encoder: MlpCache,
    gru: GruCache,
    head: MlpCache,
}

impl RecurrentNet {
    /// Fresh weights: encoder widths `encoder` (non-empty), GRU `hidden`,
    /// head widths `head`, output `out` with gain `out_gain`.
    #[allow(clippy::too_many_arguments)]
    pub fn new<R: Rng + ?Sized>(
        rng: &mut R,
        input: usize,
        encoder: &[usize],
        hidden: usize,
        head: &[usize],
        out: usize,
        act: Act,
        out_gain: f64,
    ) -> Self {
        let (last, inner) = match encoder.split_last() {
            Some((l, i)) => (*l, i),
            None => (input, &[][..]),
        };
        let mut enc = Mlp::new(rng, input, inner, last, act, act.gain());
        enc.act_out = true;
        let gru = Gru::new(rng, last, hidden);
        let head = Mlp::new(rng, hidden, head, out, act, out_gain);
        RecurrentNet {
            encoder: enc,
            gru,
            head,
        }
    }

    /// GRU state size `H`.
    pub fn hidden(&self) -> usize {
        self.gru.hidden()
    }

    /// Outputs `[out, T·B]` over sequences `x` (`[in, T·B]`).
    pub fn forward(&self, x: &DMatrix<f64>, seq: &Seq) -> (DMatrix<f64>, RecurrentCache) {
        let (e, ce) = self.encoder.forward(x);
        let (hs, cg) = self.gru.forward(&e, seq);
        let (y, ch) = self.head.forward(&hs);
        (
            y,
            RecurrentCache {
                encoder: ce,
                gru: cg,
                head: ch,
            },
        )
    }

    /// Accumulates gradients for `dy` (`[out, T·B]`); returns `∂L/∂x`.
    pub fn backward(&mut self, c: &RecurrentCache, dy: &DMatrix<f64>) -> DMatrix<f64> {
        let dh = self.head.backward(&c.head, dy);
        let de = self.gru.backward(&c.gru, &dh);
        self.encoder.backward(&c.encoder, &de)
    }

    /// One step for `B` streams: `x` `[in, B]`, `h` `[H, B]` advanced in place.
    pub fn step(&self, x: &DMatrix<f64>, h: &mut DMatrix<f64>) -> DMatrix<f64> {
        let e = self.encoder.predict(x);
        self.gru.step(&e, h);
        self.head.predict(h)
    }

    /// Parameters: encoder, GRU, head.
    pub fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut v: Vec<&mut Param> = self.encoder.params_mut().collect();
        v.extend(self.gru.params_mut());
        v.extend(self.head.params_mut());
        v
    }

    /// Read-only, same order.
    pub fn params(&self) -> Vec<&Param> {
        let mut v: Vec<&Param> = self.encoder.params().collect();
        v.extend(self.gru.params());
        v.extend(self.head.params());
        v
    }

    /// The export description: encoder layers, `gru`, head layers.
    pub fn to_network(&self) -> Network {
        let mut layers = self.encoder.to_network().layers;
        layers.push(self.gru.to_layer());
        layers.extend(self.head.to_network().layers);
        Network {
            input_dim: self.encoder.input_dim,
            layers,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn gradients_through_encoder_gru_and_head_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut net = RecurrentNet::new(
            &mut rng,
            3,
            &[5],
            4,
            &[6],
            2,
            Act::LeakyRelu { alpha: 0.1 },
            1.0,
        );
        for p in net.params_mut() {
            p.value = p.value.map(|v| v + rng.gen_range(-0.3..0.3));
        }
        let (t, b) = (4, 2);
        let x = DMatrix::from_fn(3, t * b, |_, _| rng.gen_range(-1.0..1.0));
        let mut reset = vec![false; t * b];
        reset[2 * b] = true;
        let seq = Seq {
            steps: t,
            width: b,
            reset,
            h0: DMatrix::from_fn(4, b, |_, _| rng.gen_range(-0.5..0.5)),
        };
        let w = DMatrix::from_fn(2, t * b, |_, _| rng.gen_range(-1.0..1.0));
        let loss = |n: &RecurrentNet| -> f64 {
            let (y, _) = n.forward(&x, &seq);
            y.iter().zip(w.iter()).map(|(y, w)| w * y * y).sum()
        };
        let (y, cache) = net.forward(&x, &seq);
        for p in net.params_mut() {
            p.zero_grad();
        }
        net.backward(&cache, &y.zip_map(&w, |y, w| 2.0 * w * y));
        let grads: Vec<DMatrix<f64>> = net.params().iter().map(|p| p.grad.clone()).collect();
        // The encoder and head run in f32: a step well above their rounding.
        let eps = 1e-3;
        for (pi, g) in grads.iter().enumerate() {
            for e in 0..g.len() {
                let (mut plus, mut minus) = (net.clone(), net.clone());
                plus.params_mut()[pi].value[e] += eps;
                minus.params_mut()[pi].value[e] -= eps;
                let fd = (loss(&plus) - loss(&minus)) / (2.0 * eps);
                assert!(
                    (fd - g[e]).abs() < 2e-3 * (1.0 + fd.abs()),
                    "param {pi}[{e}]: {fd} vs {}",
                    g[e]
                );
            }
        }
    }

    #[test]
    fn export_network_tracks_the_f64_net_step_by_step() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let net = RecurrentNet::new(&mut rng, 3, &[8], 6, &[8], 2, Act::Tanh, 1.0);
        let network = net.to_network();
        assert_eq!(network.check("layers"), Ok(2));
        let mut h = DMatrix::zeros(6, 1);
        let mut state = vec![];
        for _ in 0..6 {
            let x = DMatrix::from_fn(3, 1, |_, _| rng.gen_range(-1.0..1.0));
            let want = net.step(&x, &mut h);
            let got = gpo_export::reference::forward(&network.layers, x.as_slice(), &mut state);
            for (a, b) in want.iter().zip(&got) {
                assert!((a - b).abs() < 1e-5);
            }
        }
    }
}
