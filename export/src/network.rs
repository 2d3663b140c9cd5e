//! The network description: a layer list that checkpoints embed and `model.json` freezes.
//!
//! Layouts are PyTorch's: a dense weight is `[out][in]`; a GRU's `weight_ih`
//! is `[3H][I]` and `weight_hh` is `[3H][H]` with gate blocks in the order
//! r, z, n. Values are `f32`, written so that they read back bit-exactly.

use serde::{Deserialize, Serialize};

use crate::error::ModelError;
use gpo_runtime::activation::Activation;

/// One layer. The JSON form is tagged by `"type"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Layer {
    /// `y = W x + b`, `weight` is `[out][in]`.
    Dense {
        /// `[out][in]`.
        weight: Vec<Vec<f32>>,
        /// `[out]`.
        bias: Vec<f32>,
    },
    /// GRU in PyTorch's convention (see `gpo_runtime::gru`).
    Gru {
        /// `[3H][I]`, blocks r, z, n.
        weight_ih: Vec<Vec<f32>>,
        /// `[3H][H]`, blocks r, z, n.
        weight_hh: Vec<Vec<f32>>,
        /// `[3H]`.
        bias_ih: Vec<f32>,
        /// `[3H]`.
        bias_hh: Vec<f32>,
    },
    /// `y = clip((x − mean)·inv_std, ±clip)`; `clip: null` means none.
    Normalize {
        /// `[n]`.
        mean: Vec<f32>,
        /// `[n]`.
        inv_std: Vec<f32>,
        /// Symmetric limit, `> 0`, or `None`.
        clip: Option<f32>,
    },
    /// Rectified linear unit.
    Relu,
    /// Leaky ReLU with slope `alpha` below zero.
    LeakyRelu {
        /// Slope for negative inputs.
        alpha: f32,
    },
    /// `tanh`.
    Tanh,
    /// Logistic sigmoid.
    Sigmoid,
    /// `x·sigmoid(x)`.
    Silu,
    /// ELU with scale `alpha`.
    Elu {
        /// Scale of the negative branch.
        alpha: f32,
    },
    /// No-op.
    Identity,
}

/// The `"type"` names of [`Layer`], for error messages about unknown layers.
pub const LAYER_TYPES: [&str; 10] = [
    "dense",
    "gru",
    "normalize",
    "relu",
    "leaky_relu",
    "tanh",
    "sigmoid",
    "silu",
    "elu",
    "identity",
];

/// A network: the input width and the layers applied in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Network {
    /// Length of the input vector.
    pub input_dim: usize,
    /// Layers, first to last.
    pub layers: Vec<Layer>,
}

impl Layer {
    /// The runtime activation of an element-wise layer, `None` otherwise.
    pub fn activation(&self) -> Option<Activation> {
        Some(match self {
            Layer::Relu => Activation::Relu,
            Layer::LeakyRelu { alpha } => Activation::LeakyRelu(*alpha),
            Layer::Tanh => Activation::Tanh,
            Layer::Sigmoid => Activation::Sigmoid,
            Layer::Silu => Activation::Silu,
            Layer::Elu { alpha } => Activation::Elu(*alpha),
            Layer::Identity => Activation::Identity,
            Layer::Dense { .. } | Layer::Gru { .. } | Layer::Normalize { .. } => return None,
        })
    }

    /// The `"type"` name of this layer.
    pub fn type_name(&self) -> &'static str {
        match self {
            Layer::Dense { .. } => "dense",
            Layer::Gru { .. } => "gru",
            Layer::Normalize { .. } => "normalize",
            Layer::Relu => "relu",
            Layer::LeakyRelu { .. } => "leaky_relu",
            Layer::Tanh => "tanh",
            Layer::Sigmoid => "sigmoid",
            Layer::Silu => "silu",
            Layer::Elu { .. } => "elu",
            Layer::Identity => "identity",
        }
    }

    /// Hidden size of a GRU layer.
    pub fn gru_hidden(&self) -> Option<usize> {
        match self {
            Layer::Gru { weight_hh, .. } => weight_hh.first().map(Vec::len),
            _ => None,
        }
    }

    /// Checks this layer against its input width and returns its output
    /// width. `field` is the layer's path, e.g. `layers[2]`.
    pub fn check(&self, field: &str, in_dim: usize) -> Result<usize, ModelError> {
        match self {
            Layer::Dense { weight, bias } => {
                check_matrix(&format!("{field}.weight"), weight, bias.len(), in_dim)?;
                check_finite(&format!("{field}.bias"), bias)?;
                if weight.is_empty() {
                    return Err(ModelError::DimMismatch {
                        field: format!("{field}.weight"),
                        expected: 1,
                        got: 0,
                    });
                }
                Ok(bias.len())
            }
            Layer::Gru {
                weight_ih,
                weight_hh,
                bias_ih,
                bias_hh,
            } => {
                let hidden = weight_hh.first().map_or(0, Vec::len);
                if hidden == 0 {
                    return Err(ModelError::DimMismatch {
                        field: format!("{field}.weight_hh[0]"),
                        expected: 1,
                        got: 0,
                    });
                }
                check_matrix(&format!("{field}.weight_ih"), weight_ih, 3 * hidden, in_dim)?;
                check_matrix(&format!("{field}.weight_hh"), weight_hh, 3 * hidden, hidden)?;
                check_len(&format!("{field}.bias_ih"), bias_ih.len(), 3 * hidden)?;
                check_len(&format!("{field}.bias_hh"), bias_hh.len(), 3 * hidden)?;
                check_finite(&format!("{field}.bias_ih"), bias_ih)?;
                check_finite(&format!("{field}.bias_hh"), bias_hh)?;
                Ok(hidden)
            }
            Layer::Normalize {
                mean,
                inv_std,
                clip,
            } => {
                check_len(&format!("{field}.mean"), mean.len(), in_dim)?;
                check_len(&format!("{field}.inv_std"), inv_std.len(), in_dim)?;
                check_finite(&format!("{field}.mean"), mean)?;
                check_finite(&format!("{field}.inv_std"), inv_std)?;
                if let Some(c) = clip {
                    check_finite(&format!("{field}.clip"), &[*c])?;
                    if *c <= 0.0 {
                        return Err(ModelError::InvalidValue {
                            field: format!("{field}.clip"),
                            value: format!("{c:?}"),
                            reason: "a clip must be positive (use null for none)".into(),
                        });
                    }
                }
                Ok(in_dim)
            }
            Layer::LeakyRelu { alpha } | Layer::Elu { alpha } => {
                check_finite(&format!("{field}.alpha"), &[*alpha])?;
                Ok(in_dim)
            }
            Layer::Relu | Layer::Tanh | Layer::Sigmoid | Layer::Silu | Layer::Identity => {
                Ok(in_dim)
            }
        }
    }

    /// Multiply-accumulates of one inference through this layer.
    pub fn macs(&self, in_dim: usize) -> usize {
        match self {
            Layer::Dense { bias, .. } => bias.len() * in_dim,
            Layer::Gru { weight_hh, .. } => {
                let h = weight_hh.first().map_or(0, Vec::len);
                3 * h * (in_dim + h)
            }
            _ => 0,
        }
    }

    /// Number of stored `f32` parameters.
    pub fn params(&self) -> usize {
        match self {
            Layer::Dense { weight, bias } => {
                weight.iter().map(Vec::len).sum::<usize>() + bias.len()
            }
            Layer::Gru {
                weight_ih,
                weight_hh,
                bias_ih,
                bias_hh,
            } => {
                weight_ih
                    .iter()
                    .chain(weight_hh)
                    .map(Vec::len)
                    .sum::<usize>()
                    + bias_ih.len()
                    + bias_hh.len()
            }
            Layer::Normalize {
                mean,
                inv_std,
                clip,
            } => mean.len() + inv_std.len() + usize::from(clip.is_some()),
            Layer::LeakyRelu { .. } | Layer::Elu { .. } => 1,
            Layer::Relu | Layer::Tanh | Layer::Sigmoid | Layer::Silu | Layer::Identity => 0,
        }
    }
}

impl Network {
    /// Validates every layer in order and returns the output width.
    pub fn check(&self, field: &str) -> Result<usize, ModelError> {
        check_layers(field, &self.layers, self.input_dim)
    }
}

/// Validates a layer chain starting at `in_dim`; `field` names the list
/// (`layers`, `policy.learner.network.layers`, …).
pub fn check_layers(field: &str, layers: &[Layer], in_dim: usize) -> Result<usize, ModelError> {
    Ok(layer_outputs(field, layers, in_dim)?
        .last()
        .copied()
        .unwrap_or(in_dim))
}

/// Validates a layer chain and returns each layer's output width, in order.
pub fn layer_outputs(
    field: &str,
    layers: &[Layer],
    in_dim: usize,
) -> Result<Vec<usize>, ModelError> {
    if in_dim == 0 {
        return Err(ModelError::DimMismatch {
            field: format!("{field} input"),
            expected: 1,
            got: 0,
        });
    }
    let mut dim = in_dim;
    layers
        .iter()
        .enumerate()
        .map(|(i, layer)| {
            dim = layer.check(&format!("{field}[{i}]"), dim)?;
            Ok(dim)
        })
        .collect()
}

pub(crate) fn check_len(field: &str, got: usize, expected: usize) -> Result<(), ModelError> {
    if got == expected {
        Ok(())
    } else {
        Err(ModelError::DimMismatch {
            field: field.to_owned(),
            expected,
            got,
        })
    }
}

pub(crate) fn check_finite(field: &str, values: &[f32]) -> Result<(), ModelError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) if values.len() == 1 => Err(ModelError::NonFinite {
            field: field.to_owned(),
            value: values[i].into(),
        }),
        Some(i) => Err(ModelError::NonFinite {
            field: format!("{field}[{i}]"),
            value: values[i].into(),
        }),
    }
}

fn check_matrix(field: &str, m: &[Vec<f32>], rows: usize, cols: usize) -> Result<(), ModelError> {
    check_len(field, m.len(), rows)?;
    for (r, row) in m.iter().enumerate() {
        check_len(&format!("{field}[{r}]"), row.len(), cols)?;
        check_finite(&format!("{field}[{r}]"), row)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_form_is_tagged_snake_case() {
        let l = Layer::LeakyRelu { alpha: 0.01 };
        assert_eq!(
            serde_json::to_string(&l).unwrap(),
            r#"{"type":"leaky_relu","alpha":0.01}"#
        );
        let names: Vec<&str> = [
            Layer::Dense {
                weight: vec![],
                bias: vec![],
            },
            Layer::Gru {
                weight_ih: vec![],
                weight_hh: vec![],
                bias_ih: vec![],
                bias_hh: vec![],
            },
            Layer::Normalize {
                mean: vec![],
                inv_std: vec![],
                clip: None,
            },
            Layer::Relu,
            Layer::LeakyRelu { alpha: 0.0 },
            Layer::Tanh,
            Layer::Sigmoid,
            Layer::Silu,
            Layer::Elu { alpha: 1.0 },
            Layer::Identity,
        ]
        .iter()
        .map(Layer::type_name)
        .collect();
        assert_eq!(names, LAYER_TYPES);
    }

    #[test]
    fn shape_errors_name_the_field() {
        let net = Network {
            input_dim: 3,
            layers: vec![Layer::Dense {
                weight: vec![vec![1.0, 2.0, 3.0], vec![1.0, 2.0]],
                bias: vec![0.0, 0.0],
            }],
        };
        assert_eq!(
            net.check("layers"),
            Err(ModelError::DimMismatch {
                field: "layers[0].weight[1]".into(),
                expected: 3,
                got: 2
            })
        );
    }

    #[test]
    fn non_finite_names_layer_and_index() {
        let net = Network {
            input_dim: 2,
            layers: vec![
                Layer::Tanh,
                Layer::Dense {
                    weight: vec![vec![1.0, f32::NAN]],
                    bias: vec![0.0],
                },
            ],
        };
        match net.check("layers") {
            Err(ModelError::NonFinite { field, value }) => {
                assert_eq!(field, "layers[1].weight[0][1]");
                assert!(value.is_nan());
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn gru_macs_and_output() {
        let h = 2;
        let gru = Layer::Gru {
            weight_ih: vec![vec![0.0; 3]; 3 * h],
            weight_hh: vec![vec![0.0; h]; 3 * h],
            bias_ih: vec![0.0; 3 * h],
            bias_hh: vec![0.0; 3 * h],
        };
        assert_eq!(gru.check("l", 3), Ok(2));
        assert_eq!(gru.macs(3), 3 * 2 * (3 + 2));
        assert_eq!(gru.params(), 6 * 3 + 6 * 2 + 12);
    }
}
