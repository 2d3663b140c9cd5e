//! An f64 reference forward pass, written independently of the runtime, for tolerance checks.
//!
//! It evaluates a model or a checkpoint's *unfrozen* learner (full shared
//! input, normaliser applied in f64) with `f64` arithmetic and `std`'s
//! transcendentals, so tests can bound how far the f32 kernels and the freeze
//! drift from exact arithmetic.

use crate::checkpoint::{CheckpointView, InputLayout};
use crate::model::{ActionHead, Model};
use crate::network::Layer;

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn matvec(w: &[Vec<f32>], b: &[f32], x: &[f64]) -> Vec<f64> {
    w.iter()
        .zip(b)
        .map(|(row, b)| {
            f64::from(*b)
                + row
                    .iter()
                    .zip(x)
                    .map(|(w, x)| f64::from(*w) * x)
                    .sum::<f64>()
        })
        .collect()
}

/// Runs `layers` on `x`; `state` holds one hidden vector per GRU layer
/// (created as zeros on first use).
pub fn forward(layers: &[Layer], x: &[f64], state: &mut Vec<Vec<f64>>) -> Vec<f64> {
    let mut cur = x.to_vec();
    let mut gru_index = 0;
    for layer in layers {
        cur = match layer {
            Layer::Dense { weight, bias } => matvec(weight, bias, &cur),
            Layer::Normalize {
                mean,
                inv_std,
                clip,
            } => cur
                .iter()
                .zip(mean.iter().zip(inv_std))
                .map(|(x, (m, k))| {
                    let u = (x - f64::from(*m)) * f64::from(*k);
                    clip.map_or(u, |c| u.clamp(-f64::from(c), f64::from(c)))
                })
                .collect(),
            Layer::Gru {
                weight_ih,
                weight_hh,
                bias_ih,
                bias_hh,
            } => {
                let hd = weight_hh.first().map_or(0, Vec::len);
                if state.len() <= gru_index {
                    state.push(vec![0.0; hd]);
                }
                let h = &mut state[gru_index];
                gru_index += 1;
                let gi = matvec(weight_ih, bias_ih, &cur);
                let gh = matvec(weight_hh, bias_hh, h);
                let next: Vec<f64> = (0..hd)
                    .map(|j| {
                        let r = sigmoid(gi[j] + gh[j]);
                        let z = sigmoid(gi[hd + j] + gh[hd + j]);
                        let n = (gi[2 * hd + j] + r * gh[2 * hd + j]).tanh();
                        (1.0 - z) * n + z * h[j]
                    })
                    .collect();
                h.clone_from(&next);
                next
            }
            Layer::Relu => cur.iter().map(|x| x.max(0.0)).collect(),
            Layer::LeakyRelu { alpha } => cur
                .iter()
                .map(|&x| if x < 0.0 { f64::from(*alpha) * x } else { x })
                .collect(),
            Layer::Tanh => cur.iter().map(|x| x.tanh()).collect(),
            Layer::Sigmoid => cur.iter().map(|&x| sigmoid(x)).collect(),
            Layer::Silu => cur.iter().map(|&x| x * sigmoid(x)).collect(),
            Layer::Elu { alpha } => cur
                .iter()
                .map(|&x| {
                    if x > 0.0 {
                        x
                    } else {
                        f64::from(*alpha) * x.exp_m1()
                    }
                })
                .collect(),
            Layer::Identity => cur,
        };
    }
    cur
}

/// The head in f64: continuous actions, or the logits (argmax left to the caller,
/// who also wants the margin).
pub fn head(head: &ActionHead, y: &[f64]) -> Vec<f64> {
    match head {
        ActionHead::TanhGaussianMean { low, high } => y
            .iter()
            .zip(low.iter().zip(high))
            .map(|(x, (l, h))| {
                f64::from(*l) + (f64::from(*h) - f64::from(*l)) * 0.5 * (x.tanh() + 1.0)
            })
            .collect(),
        ActionHead::GaussianMean { low, high } => y
            .iter()
            .zip(low.iter().zip(high))
            .map(|(x, (l, h))| x.clamp(f64::from(*l), f64::from(*h)))
            .collect(),
        ActionHead::CategoricalArgmax { .. } | ActionHead::Identity { .. } => y.to_vec(),
    }
}

/// A frozen model's head input for `obs`.
pub fn model_head_input(model: &Model, obs: &[f64], state: &mut Vec<Vec<f64>>) -> Vec<f64> {
    forward(&model.layers, obs, state)
}

/// The head input of a checkpoint's learner, computed from the checkpoint as
/// trained: the full network input (`[0, o, learner_indicator]` for a
/// shared network), the normaliser in f64, every output of the network, then
/// the first `head_dim` outputs (the deployed `loc`, mean or logits).
pub fn checkpoint_head_input(
    view: &CheckpointView,
    obs: &[f64],
    state: &mut Vec<Vec<f64>>,
    head_dim: usize,
) -> Vec<f64> {
    let mut input: Vec<f64> = match view.policy.learner_input {
        InputLayout::Direct => obs.to_vec(),
        InputLayout::Shared {
            learner_indicator, ..
        } => {
            let mut v = vec![0.0; view.task.state_dim];
            v.extend_from_slice(obs);
            v.push(f64::from(learner_indicator));
            v
        }
    };
    if let Some(n) = &view.policy.learner.normalizer {
        let inv = n.inv_std();
        input = input
            .iter()
            .enumerate()
            .map(|(j, x)| n.apply(j, *x, &inv))
            .collect();
    }
    let mut out = forward(&view.policy.learner.network.layers, &input, state);
    out.truncate(head_dim);
    out
}
