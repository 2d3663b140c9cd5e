//! `freeze`: a checkpoint's learner → a learner-only [`Model`] in raw observation units.
//!
//! What is folded, and how (all arithmetic in f64, rounded to f32 once):
//! - **Constant input columns.** A shared network's learner input is
//!   `[0_S, o, c]`; the privileged block and the indicator `c` are constants,
//!   so their contribution `Σ_j W[·][j]·u_j` (with `u_j` the *normalised*
//!   constant, since the normaliser saw them too) moves into the first bias
//!   and the columns disappear.
//! - **The normaliser.** Without a clip, `W·((o − m)·k) + b = (W·diag k)·o +
//!   (b − W·(m·k))`, folded into the first linear layer. With a clip the
//!   map is not affine, so an explicit `normalize` layer over `o` stays.
//! - **The head.** A tanh-Gaussian network emits `[loc, raw_scale]`; only
//!   `loc` is deployed, so the `raw_scale` rows of the last dense layer are
//!   dropped (element-wise layers after it commute with that).
//!
//! The first layer that sees the input must be linear in it (`dense`, or a
//! `gru`, whose `W_ih x + b_ih` is folded the same way).

use std::path::Path;

use crate::checkpoint::{ActionSpace, Actor, CheckpointView, HeadParams, InputLayout};
use crate::error::{ExportError, ModelError, Result};
use crate::model::{ActionHead, Model, Provenance};
use crate::network::Layer;

/// Reads `checkpoint.json` and freezes its learner.
pub fn freeze_file(path: &Path) -> Result<Model> {
    let (view, source) = CheckpointView::load(path)?;
    freeze(&view, &source.sha256).map_err(|e| ExportError::invalid(path, e))
}

/// [`freeze_file`] on bytes already in memory (`path` is only used in messages).
pub fn freeze_bytes(bytes: &[u8], path: &Path) -> Result<Model> {
    let view: CheckpointView = crate::document::decode(
        path,
        bytes,
        crate::checkpoint::CHECKPOINT_FORMAT,
        crate::checkpoint::CHECKPOINT_VERSION,
    )?;
    view.validate().map_err(|e| ExportError::invalid(path, e))?;
    freeze(&view, &crate::document::sha256_hex(bytes)).map_err(|e| ExportError::invalid(path, e))
}

/// Freezes the learner of a validated checkpoint view.
pub fn freeze(view: &CheckpointView, checkpoint_sha256: &str) -> Result<Model, ModelError> {
    view.validate()?;
    let task = &view.task;
    let policy = &view.policy;
    // The learner's `o`: the observation, or a history learner's window of them.
    let o = policy.observed_dim(task);
    let (constants, obs_cols): (Vec<(usize, f64)>, Vec<usize>) = match policy.learner_input {
        InputLayout::Direct => (vec![], (0..o).collect()),
        InputLayout::Shared {
            learner_indicator, ..
        } => {
            let s = task.state_dim;
            let mut c: Vec<(usize, f64)> = (0..s).map(|j| (j, 0.0)).collect();
            c.push((s + o, f64::from(learner_indicator)));
            (c, (s..s + o).collect())
        }
    };
    let mut layers = fold_input(&policy.learner, &constants, &obs_cols)?;
    let head = match (&policy.head, &task.action) {
        (HeadParams::TanhGaussian { .. }, ActionSpace::Continuous { low, high }) => {
            keep_first_outputs(&mut layers, low.len())?;
            ActionHead::TanhGaussianMean {
                low: low.clone(),
                high: high.clone(),
            }
        }
        (HeadParams::Gaussian { .. }, ActionSpace::Continuous { low, high }) => {
            ActionHead::GaussianMean {
                low: low.clone(),
                high: high.clone(),
            }
        }
        (HeadParams::Categorical, ActionSpace::Discrete { n }) => {
            ActionHead::CategoricalArgmax { actions: *n }
        }
        (head, action) => {
            return Err(ModelError::Unsupported {
                field: "policy.head".into(),
                reason: format!("head {head:?} does not fit action space {action:?}"),
            })
        }
    };
    let provenance = Provenance {
        checkpoint_sha256: checkpoint_sha256.to_owned(),
        task: task.name.clone(),
        algo: view.algo.clone(),
        seed: view.seed,
        env_steps: view.env_steps,
    };
    let model = Model::new(provenance, task.obs_dim, layers, head)
        .with_names(task.obs_names.clone(), task.action_names.clone())
        .with_history(policy.history.unwrap_or(1));
    model.validate()?;
    Ok(model)
}

/// Removes constant columns and the (clip-free) normaliser from the first
/// linear layer; returns the new layer list over the raw observation.
fn fold_input(
    actor: &Actor,
    constants: &[(usize, f64)],
    obs_cols: &[usize],
) -> Result<Vec<Layer>, ModelError> {
    let mut layers = actor.network.layers.clone();
    let norm = actor.normalizer.as_ref();
    if constants.is_empty() && norm.is_none() {
        return Ok(layers);
    }
    let inv = norm.map(|n| n.inv_std());
    // u_j for a constant column: the normalised constant the network saw.
    let constant_u = |j: usize, v: f64| match (norm, &inv) {
        (Some(n), Some(inv)) => n.apply(j, v, inv),
        _ => v,
    };
    let fold_affine = norm.is_some_and(|n| n.clip.is_none());
    let fold = |weight: &mut Vec<Vec<f32>>, bias: &mut Vec<f32>| {
        for (row, b) in weight.iter_mut().zip(bias.iter_mut()) {
            let mut acc = f64::from(*b);
            for &(j, v) in constants {
                acc += f64::from(row[j]) * constant_u(j, v);
            }
            let new_row: Vec<f32> = match (fold_affine, norm, &inv) {
                (true, Some(n), Some(inv)) => obs_cols
                    .iter()
                    .map(|&j| {
                        let w = f64::from(row[j]) * inv[j];
                        acc -= w * n.mean[j];
                        w as f32
                    })
                    .collect(),
                _ => obs_cols.iter().map(|&j| row[j]).collect(),
            };
            *row = new_row;
            *b = acc as f32;
        }
    };
    match layers.first_mut() {
        Some(Layer::Dense { weight, bias }) => fold(weight, bias),
        Some(Layer::Gru { weight_ih, bias_ih, .. }) => fold(weight_ih, bias_ih),
        other => {
            return Err(ModelError::Unsupported {
                field: "policy.learner.network.layers[0]".into(),
                reason: format!(
                    "the first layer must be dense or gru to fold constant inputs and the normaliser into, found {}",
                    other.map_or("nothing", |l| l.type_name())
                ),
            })
        }
    }
    if let (Some(n), Some(inv), false) = (norm, &inv, fold_affine) {
        let clip = n.clip.map(|c| c as f32);
        layers.insert(
            0,
            Layer::Normalize {
                mean: obs_cols.iter().map(|&j| n.mean[j] as f32).collect(),
                inv_std: obs_cols.iter().map(|&j| inv[j] as f32).collect(),
                clip,
            },
        );
    }
    Ok(layers)
}

/// Keeps the first `keep` outputs of the network by truncating its last
/// dense layer; only element-wise layers may follow it.
fn keep_first_outputs(layers: &mut [Layer], keep: usize) -> Result<(), ModelError> {
    let last = layers.iter().rposition(|l| l.activation().is_none());
    match last.map(|i| (i, &mut layers[i])) {
        Some((_, Layer::Dense { weight, bias })) => {
            weight.truncate(keep);
            bias.truncate(keep);
            Ok(())
        }
        found => Err(ModelError::Unsupported {
            field: found.map_or("policy.learner.network.layers".into(), |(i, _)| {
                format!("policy.learner.network.layers[{i}]")
            }),
            reason: "a tanh-Gaussian network must end in a dense layer (then only element-wise layers) so that \
                     the raw_scale outputs can be dropped"
                .into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checkpoint::{Normalizer, PolicySection, TaskInfo};
    use crate::network::Network;

    fn view(layout: InputLayout, normalizer: Option<Normalizer>, in_dim: usize) -> CheckpointView {
        CheckpointView {
            format: "gpo-checkpoint".into(),
            version: 1,
            task: TaskInfo {
                name: "toy".into(),
                obs_dim: 1,
                state_dim: 1,
                action: ActionSpace::Continuous {
                    low: vec![-1.0],
                    high: vec![1.0],
                },
                obs_names: vec![],
                action_names: vec![],
            },
            algo: "gpo-clip".into(),
            seed: 0,
            env_steps: 0,
            policy: PolicySection {
                learner_input: layout,
                learner: Actor {
                    normalizer,
                    network: Network {
                        input_dim: in_dim,
                        layers: vec![Layer::Dense {
                            weight: vec![vec![2.0; in_dim], vec![5.0; in_dim]],
                            bias: vec![0.5, 9.0],
                        }],
                    },
                },
                guider: None,
                head: HeadParams::TanhGaussian { min_scale: 0.001 },
                history: None,
            },
        }
    }

    #[test]
    fn shared_layout_folds_zero_block_and_indicator() {
        // Input [s, o, c], learner c = 1, no normaliser, W row 0 = [2, 2, 2], b = 0.5:
        // y = 0.5 + 2·0 + 2·o + 2·1 → W' = [2], b' = 2.5. Row 1 (raw_scale) is dropped.
        let v = view(
            InputLayout::Shared {
                guider_indicator: 0.0,
                learner_indicator: 1.0,
            },
            None,
            3,
        );
        let m = freeze(&v, "abc").unwrap();
        assert_eq!(
            m.layers,
            vec![Layer::Dense {
                weight: vec![vec![2.0]],
                bias: vec![2.5]
            }]
        );
        assert_eq!(
            m.head,
            ActionHead::TanhGaussianMean {
                low: vec![-1.0],
                high: vec![1.0]
            }
        );
        assert_eq!(m.provenance.checkpoint_sha256, "abc");
    }

    #[test]
    fn normaliser_without_clip_folds_into_first_layer() {
        // Columns [s, o, c]: mean [1, 2, 0.5], var+eps [4, 16, 0.25] → k = [0.5, 0.25, 2].
        // Learner input [0, o, 0]: u_s = (0−1)·0.5 = −0.5, u_c = (0−0.5)·2 = −1.
        // y = 0.5 + 2·(−0.5) + 2·(o−2)·0.25 + 2·(−1) = 0.5·o − 3.5.
        let n = Normalizer {
            mean: vec![1.0, 2.0, 0.5],
            var: vec![4.0, 16.0, 0.25],
            count: 10.0,
            eps: 0.0,
            clip: None,
        };
        let v = view(
            InputLayout::Shared {
                guider_indicator: 1.0,
                learner_indicator: 0.0,
            },
            Some(n),
            3,
        );
        let m = freeze(&v, "").unwrap();
        assert_eq!(
            m.layers,
            vec![Layer::Dense {
                weight: vec![vec![0.5]],
                bias: vec![-3.5]
            }]
        );
    }

    #[test]
    fn normaliser_with_clip_stays_explicit() {
        // Direct input [o]: mean 2, k = 0.25, clip 3; the dense layer is unchanged.
        let n = Normalizer {
            mean: vec![2.0],
            var: vec![16.0],
            count: 10.0,
            eps: 0.0,
            clip: Some(3.0),
        };
        let mut v = view(InputLayout::Direct, Some(n), 1);
        v.task.state_dim = 0;
        let m = freeze(&v, "").unwrap();
        assert_eq!(
            m.layers,
            vec![
                Layer::Normalize {
                    mean: vec![2.0],
                    inv_std: vec![0.25],
                    clip: Some(3.0)
                },
                Layer::Dense {
                    weight: vec![vec![2.0]],
                    bias: vec![0.5]
                }
            ]
        );
    }

    #[test]
    fn first_layer_must_be_linear() {
        let mut v = view(
            InputLayout::Shared {
                guider_indicator: 1.0,
                learner_indicator: 0.0,
            },
            None,
            3,
        );
        v.policy.learner.network.layers.insert(0, Layer::Tanh);
        let e = freeze(&v, "").unwrap_err();
        assert!(
            matches!(&e, ModelError::Unsupported { field, .. } if field == "policy.learner.network.layers[0]"),
            "{e}"
        );
    }
}
