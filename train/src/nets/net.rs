//! A trainable network of either kind: feed-forward ([`Mlp`]) or recurrent ([`RecurrentNet`]).
//!
//! Checkpoints store the inner network as it is (`untagged`), so a
//! feed-forward network reads and writes exactly as before recurrent
//! networks existed.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::gru::Seq;
use super::mlp::{Mlp, MlpCache};
use super::param::Param;
use super::recurrent::{RecurrentCache, RecurrentNet};
use gpo_export::network::Network;

/// Either network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Net {
    /// Feed-forward.
    Mlp(Mlp),
    /// Encoder → GRU → head.
    Recurrent(Box<RecurrentNet>),
}

/// Forward-pass state of either kind.
#[derive(Debug, Clone)]
pub enum NetCache {
    /// Of [`Net::Mlp`].
    Mlp(MlpCache),
    /// Of [`Net::Recurrent`].
    Recurrent(Box<RecurrentCache>),
}

impl Net {
    /// GRU state size, if recurrent.
    pub fn hidden(&self) -> Option<usize> {
        match self {
            Net::Mlp(_) => None,
            Net::Recurrent(r) => Some(r.hidden()),
        }
    }

    /// Training forward pass over `x` (`[in, N]`). A recurrent network reads
    /// the columns as the sequences `seq` describes; without one it runs
    /// each column as a one-step sequence from a zero state.
    pub fn forward(&self, x: &DMatrix<f64>, seq: Option<&Seq>) -> (DMatrix<f64>, NetCache) {
        match self {
            Net::Mlp(m) => {
                let (y, c) = m.forward(x);
                (y, NetCache::Mlp(c))
            }
            Net::Recurrent(r) => {
                let one_step;
                let seq = match seq {
                    Some(s) => s,
                    None => {
                        one_step = Seq {
                            steps: 1,
                            width: x.ncols(),
                            reset: vec![true; x.ncols()],
                            h0: DMatrix::zeros(r.hidden(), x.ncols()),
                        };
                        &one_step
                    }
                };
                let (y, c) = r.forward(x, seq);
                (y, NetCache::Recurrent(Box::new(c)))
            }
        }
    }

    /// Accumulates gradients for `dy`; returns `∂L/∂x`. A cache of the
    /// other kind (not from this network's [`Net::forward`]) contributes
    /// no gradient.
    pub fn backward(&mut self, cache: &NetCache, dy: &DMatrix<f64>) -> DMatrix<f64> {
        match (self, cache) {
            (Net::Mlp(m), NetCache::Mlp(c)) => m.backward(c, dy),
            (Net::Recurrent(r), NetCache::Recurrent(c)) => r.backward(c, dy),
            (net, _) => DMatrix::zeros(net.input_dim(), dy.ncols()),
        }
    }

    /// Acting: one step for `B` columns. `h` is the recurrent state `[H, B]`
    /// (advanced in place); feed-forward networks ignore it.
    pub fn step(&self, x: &DMatrix<f64>, h: Option<&mut DMatrix<f64>>) -> DMatrix<f64> {
        match (self, h) {
            (Net::Mlp(m), _) => m.predict(x),
            (Net::Recurrent(r), Some(h)) => r.step(x, h),
            (Net::Recurrent(r), None) => r.step(x, &mut DMatrix::zeros(r.hidden(), x.ncols())),
        }
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        match self {
            Net::Mlp(m) => m.input_dim,
            Net::Recurrent(r) => r.encoder.input_dim,
        }
    }

    /// Parameters in a fixed order.
    pub fn params_mut(&mut self) -> Vec<&mut Param> {
        match self {
            Net::Mlp(m) => m.params_mut().collect(),
            Net::Recurrent(r) => r.params_mut(),
        }
    }

    /// Read-only, same order.
    pub fn params(&self) -> Vec<&Param> {
        match self {
            Net::Mlp(m) => m.params().collect(),
            Net::Recurrent(r) => r.params(),
        }
    }

    /// The export description.
    pub fn to_network(&self) -> Network {
        match self {
            Net::Mlp(m) => m.to_network(),
            Net::Recurrent(r) => r.to_network(),
        }
    }
}

impl From<Mlp> for Net {
    fn from(m: Mlp) -> Self {
        Net::Mlp(m)
    }
}
