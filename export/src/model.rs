//! `model.json`: the frozen learner that codegen, the interpreter and `gpo-verify` consume.
//!
//! A model maps a raw observation (`obs_dim` values in task units and order)
//! through `layers` to the head's input, and the head to the deployed action.
//! It holds the learner only: no guider, no critic, no privileged inputs.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::document;
use crate::error::{ExportError, ModelError, Result};
use crate::network::{check_finite, check_len, layer_outputs, Layer};

/// `format` of a model document.
pub const MODEL_FORMAT: &str = "gpo-model";
/// The model version this build reads and writes.
pub const MODEL_VERSION: u64 = 1;

/// How the last layer becomes an action (see `gpo_runtime::head`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ActionHead {
    /// `low + (high − low)·(tanh(loc) + 1)/2` per dimension; input is `loc`, `[A]`.
    TanhGaussianMean {
        /// Lower actuator limits, `[A]`.
        low: Vec<f32>,
        /// Upper actuator limits, `[A]`.
        high: Vec<f32>,
    },
    /// The Gaussian mean clipped to `[low, high]`; input is the mean, `[A]`.
    GaussianMean {
        /// Lower actuator limits, `[A]`.
        low: Vec<f32>,
        /// Upper actuator limits, `[A]`.
        high: Vec<f32>,
    },
    /// Index of the largest of `actions` logits, lowest on ties.
    CategoricalArgmax {
        /// Number of discrete actions.
        actions: usize,
    },
    /// The network's output as it is, `[outputs]`: imported models whose
    /// head is not known, and verification benchmarks (VNN-COMP's `Y`).
    Identity {
        /// Output length.
        outputs: usize,
    },
}

impl ActionHead {
    /// Width of the head's input (the network's output).
    pub fn input_dim(&self) -> usize {
        match self {
            ActionHead::TanhGaussianMean { low, .. } | ActionHead::GaussianMean { low, .. } => {
                low.len()
            }
            ActionHead::CategoricalArgmax { actions } => *actions,
            ActionHead::Identity { outputs } => *outputs,
        }
    }

    /// Continuous limits, if any.
    pub fn limits(&self) -> Option<(&[f32], &[f32])> {
        match self {
            ActionHead::TanhGaussianMean { low, high } | ActionHead::GaussianMean { low, high } => {
                Some((low, high))
            }
            ActionHead::CategoricalArgmax { .. } | ActionHead::Identity { .. } => None,
        }
    }

    /// The head's `"type"` name in `model.json`.
    pub fn type_name(&self) -> &'static str {
        match self {
            ActionHead::TanhGaussianMean { .. } => "tanh_gaussian_mean",
            ActionHead::GaussianMean { .. } => "gaussian_mean",
            ActionHead::CategoricalArgmax { .. } => "categorical_argmax",
            ActionHead::Identity { .. } => "identity",
        }
    }

    fn check(&self, field: &str) -> Result<(), ModelError> {
        match self.limits() {
            Some((low, high)) => {
                if low.is_empty() {
                    return Err(ModelError::DimMismatch {
                        field: format!("{field}.low"),
                        expected: 1,
                        got: 0,
                    });
                }
                check_len(&format!("{field}.high"), high.len(), low.len())?;
                check_finite(&format!("{field}.low"), low)?;
                check_finite(&format!("{field}.high"), high)?;
                if let Some(i) = low.iter().zip(high).position(|(l, h)| l > h) {
                    return Err(ModelError::InvalidValue {
                        field: format!("{field}.low[{i}]"),
                        value: format!("{:?}", low[i]),
                        reason: format!("greater than high[{i}] = {:?}", high[i]),
                    });
                }
                Ok(())
            }
            None if self.input_dim() == 0 => Err(ModelError::DimMismatch {
                field: format!(
                    "{field}.{}",
                    if matches!(self, ActionHead::Identity { .. }) {
                        "outputs"
                    } else {
                        "actions"
                    }
                ),
                expected: 1,
                got: 0,
            }),
            None => Ok(()),
        }
    }
}

/// Where a model came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// sha256 of the checkpoint file that was frozen (lowercase hex).
    pub checkpoint_sha256: String,
    /// Task name, e.g. `cartpole-hard`.
    pub task: String,
    /// Algorithm name, e.g. `gpo-clip`.
    pub algo: String,
    /// Training seed.
    pub seed: u64,
    /// Environment steps the policy was trained for.
    pub env_steps: u64,
}

/// A frozen learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// Always [`MODEL_VERSION`].
    pub version: u64,
    /// Where it came from.
    pub provenance: Provenance,
    /// Observation length, in the task's raw units and order.
    pub obs_dim: usize,
    /// Layers from the raw observation to the head input.
    pub layers: Vec<Layer>,
    /// The action head.
    pub head: ActionHead,
    /// What each observation entry is, with its unit (`x (m)`), where the
    /// task names them: `[obs_dim]`, or empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obs_names: Vec<String>,
    /// What each action entry drives, with its scale, where the task names
    /// them: one per action component (continuous) or per choice (discrete),
    /// or empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub action_names: Vec<String>,
    /// A history controller's window `k`: `layers` read the last `k` raw
    /// observations stacked oldest first, `[o_{t−k+1}; …; o_t]`
    /// (`k·obs_dim` values); at an episode's start (after a reset) every
    /// slot holds the first observation. Absent: `layers` read the current
    /// observation. (A reader that predates this key refuses such a model
    /// rather than run it on one observation.)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history: Option<usize>,
    /// The normalisation an import folded into `layers` (`gpo import nnet`):
    /// the model reads raw units, but a benchmark's properties (VNN-COMP's
    /// ACAS Xu) are written in its normalised units. Recorded so that a
    /// property's units are a choice (`--units`), never a guess.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalisation: Option<Normalisation>,
}

/// A benchmark's normalisation folded into a model's layers: the first
/// layer is the input's `(x − mean)/range` (a `normalize` layer), and unless
/// the output scaling is `(0, 1)` the last is the output's `y·range + mean`
/// (a diagonal `dense` layer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalisation {
    /// Input means, `[obs_dim]`.
    pub input_mean: Vec<f32>,
    /// Input ranges, `[obs_dim]`.
    pub input_range: Vec<f32>,
    /// Output mean.
    pub output_mean: f32,
    /// Output range.
    pub output_range: f32,
}

impl Normalisation {
    /// Whether the output scaling is a layer of its own (not the identity).
    pub fn scales_output(&self) -> bool {
        self.output_mean != 0.0 || self.output_range != 1.0
    }
}

/// Longest history window a model may declare.
pub const MAX_HISTORY: usize = 64;

/// The names of a window of `k` observations named `names`, oldest slot
/// first: `x (m) [t−2]`, …, `x (m) [t]` (empty if `names` is).
pub fn window_names(names: &[String], k: usize) -> Vec<String> {
    (0..k)
        .flat_map(|j| {
            let lag = k - 1 - j;
            names.iter().map(move |n| {
                if lag == 0 {
                    format!("{n} [t]")
                } else {
                    format!("{n} [t−{lag}]")
                }
            })
        })
        .collect()
}

/// Shape facts of a validated model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Shape {
    /// Input width of each layer, `[layers.len()]`.
    pub layer_inputs: Vec<usize>,
    /// Output width of each layer, `[layers.len()]`.
    pub layer_outputs: Vec<usize>,
    /// Width of the action (or 1 for a categorical head's index).
    pub action_dim: usize,
}

impl Model {
    /// Builds a model with the current format and version.
    pub fn new(
        provenance: Provenance,
        obs_dim: usize,
        layers: Vec<Layer>,
        head: ActionHead,
    ) -> Self {
        Model {
            format: MODEL_FORMAT.into(),
            version: MODEL_VERSION,
            provenance,
            obs_dim,
            layers,
            head,
            obs_names: Vec::new(),
            action_names: Vec::new(),
            history: None,
            normalisation: None,
        }
    }

    /// The network in its benchmark's normalised units: this model without
    /// the recorded input normalisation (its first layer) and output scaling
    /// (its last, if any), so a property written in those units is posed on
    /// the network the benchmark defines. `None` if nothing is recorded.
    pub fn normalised(&self) -> Option<Model> {
        let n = self.normalisation.as_ref()?;
        let mut m = self.clone();
        m.normalisation = None;
        if n.scales_output() {
            m.layers.pop();
        }
        if !m.layers.is_empty() {
            m.layers.remove(0);
        }
        m.provenance.algo = format!("{} (normalised units)", self.provenance.algo);
        Some(m)
    }

    /// This model reading a window of the last `k` observations (`k > 1`),
    /// or the current one (`k ≤ 1`).
    pub fn with_history(mut self, k: usize) -> Self {
        self.history = (k > 1).then_some(k);
        self
    }

    /// Observations in the window the layers read (1 without history).
    pub fn window(&self) -> usize {
        self.history.unwrap_or(1)
    }

    /// A history model as a memoryless one over its window: `obs_dim`
    /// becomes `k·obs_dim`, the names are per slot (`x (m) [t−1]`), and
    /// acting on a window `w` gives the action the history model takes when
    /// its window holds `w`. Verification certifies this model over the
    /// stacked box. A model without history is returned as it is.
    pub fn windowed(&self) -> Model {
        let Some(k) = self.history else {
            return self.clone();
        };
        let mut m = self.clone();
        m.history = None;
        m.obs_dim = self.input_dim();
        m.obs_names = window_names(&self.obs_names, k);
        m
    }

    /// Width of the first layer's input: `window() · obs_dim`.
    pub fn input_dim(&self) -> usize {
        self.window().saturating_mul(self.obs_dim)
    }

    /// This model with the task's names of its observation and action
    /// entries (each list empty, or one name an entry).
    pub fn with_names(mut self, obs_names: Vec<String>, action_names: Vec<String>) -> Self {
        self.obs_names = obs_names;
        self.action_names = action_names;
        self
    }

    /// Checks every shape, every value's finiteness and the head; returns the
    /// shape facts that the interpreter and codegen use.
    pub fn validate(&self) -> Result<Shape, ModelError> {
        if let Some(k) = self.history {
            if !(2..=MAX_HISTORY).contains(&k) {
                return Err(ModelError::InvalidValue {
                    field: "history".into(),
                    value: k.to_string(),
                    reason: format!(
                        "a window holds 2..={MAX_HISTORY} observations (leave it out for one)"
                    ),
                });
            }
        }
        if let Some(n) = &self.normalisation {
            let bad = |reason: String| ModelError::InvalidValue {
                field: "normalisation".into(),
                value: format!("{n:?}"),
                reason,
            };
            if n.input_mean.len() != self.obs_dim || n.input_range.len() != self.obs_dim {
                return Err(bad(format!(
                    "needs {} input means and ranges",
                    self.obs_dim
                )));
            }
            if !matches!(self.layers.first(), Some(Layer::Normalize { .. })) {
                return Err(bad(
                    "the first layer must be the input's normalize layer".into()
                ));
            }
            let last_dense = matches!(self.layers.last(), Some(Layer::Dense { .. }));
            if n.scales_output() && (self.layers.len() < 2 || !last_dense) {
                return Err(bad(
                    "the last layer must be the output's scaling (dense)".into()
                ));
            }
        }
        let input = self.input_dim();
        let layer_outputs = layer_outputs("layers", &self.layers, input)?;
        self.head.check("head")?;
        let out = layer_outputs.last().copied().unwrap_or(input);
        check_len(
            "layers (output of the last layer)",
            out,
            self.head.input_dim(),
        )?;
        let layer_inputs = std::iter::once(input)
            .chain(layer_outputs.iter().copied())
            .take(self.layers.len())
            .collect();
        let action_dim = match self.head {
            ActionHead::CategoricalArgmax { .. } => 1,
            _ => self.head.input_dim(),
        };
        if !self.obs_names.is_empty() {
            check_len("obs_names", self.obs_names.len(), self.obs_dim)?;
        }
        if !self.action_names.is_empty() {
            // One name per component, or per choice of a discrete head.
            check_len(
                "action_names",
                self.action_names.len(),
                self.head.input_dim(),
            )?;
        }
        Ok(Shape {
            layer_inputs,
            layer_outputs,
            action_dim,
        })
    }

    /// The canonical bytes of this model (what [`Model::save`] writes and
    /// what its sha256 is taken of).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        document::encode(self).map_err(|e| ExportError::Json {
            path: "<model>".into(),
            field: ".".into(),
            message: e.to_string(),
        })
    }

    /// sha256 of [`Model::to_bytes`].
    pub fn sha256(&self) -> Result<String> {
        Ok(document::sha256_hex(&self.to_bytes()?))
    }

    /// Reads and validates `model.json`.
    pub fn load(path: &Path) -> Result<Model> {
        let (model, _): (Model, _) = document::read(path, MODEL_FORMAT, MODEL_VERSION)?;
        model
            .validate()
            .map_err(|e| ExportError::invalid(path, e))?;
        Ok(model)
    }

    /// Decodes and validates `model.json` bytes already in memory (`path`
    /// is only used in messages).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Model> {
        let model: Model = document::decode(path, bytes, MODEL_FORMAT, MODEL_VERSION)?;
        model
            .validate()
            .map_err(|e| ExportError::invalid(path, e))?;
        Ok(model)
    }

    /// Validates and writes `model.json` atomically.
    pub fn save(&self, path: &Path, overwrite: bool) -> Result<()> {
        self.validate().map_err(|e| ExportError::invalid(path, e))?;
        crate::output::write_file(path, &self.to_bytes()?, overwrite)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn model_with(values: Vec<f32>) -> Model {
        let n = values.len();
        Model::new(
            Provenance {
                checkpoint_sha256: "00".into(),
                task: "t".into(),
                algo: "a".into(),
                seed: 1,
                env_steps: 2,
            },
            n,
            vec![Layer::Dense {
                weight: vec![values.clone()],
                bias: vec![values[0]],
            }],
            ActionHead::GaussianMean {
                low: vec![-1.0],
                high: vec![1.0],
            },
        )
    }

    #[test]
    fn a_recorded_normalisation_must_match_the_layers_and_comes_off_as_a_view() {
        let mut m = model_with(vec![0.5, -0.25]);
        m.normalisation = Some(Normalisation {
            input_mean: vec![0.0, 1.0],
            input_range: vec![2.0, 4.0],
            output_mean: 0.0,
            output_range: 1.0,
        });
        // The first layer is not the normalisation it claims.
        let e = m.validate().unwrap_err().to_string();
        assert!(
            e.contains("normalisation") && e.contains("normalize layer"),
            "{e}"
        );
        m.layers.insert(
            0,
            Layer::Normalize {
                mean: vec![0.0, 1.0],
                inv_std: vec![0.5, 0.25],
                clip: None,
            },
        );
        m.validate().unwrap();
        let view = m.normalised().unwrap();
        assert_eq!(view.layers.len(), 1);
        assert!(matches!(view.layers[0], Layer::Dense { .. }));
        assert_eq!(view.normalisation, None);
        view.validate().unwrap();
        // Nothing recorded, no view; and the key stays out of the file.
        let plain = model_with(vec![1.0]);
        assert!(plain.normalised().is_none());
        assert!(!String::from_utf8(plain.to_bytes().unwrap())
            .unwrap()
            .contains("normalisation"));
    }

    proptest! {
        #[test]
        fn floats_round_trip_bit_exactly(bits in prop::collection::vec(any::<u32>(), 1..64)) {
            let values: Vec<f32> = bits.into_iter().map(f32::from_bits).filter(|v| v.is_finite()).collect();
            prop_assume!(!values.is_empty());
            let m = model_with(values.clone());
            let bytes = m.to_bytes().unwrap();
            let back: Model = document::decode(Path::new("m.json"), &bytes, MODEL_FORMAT, MODEL_VERSION).unwrap();
            let Layer::Dense { weight, .. } = &back.layers[0] else { panic!() };
            prop_assert_eq!(
                weight[0].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                values.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
            // Identical input gives identical bytes.
            prop_assert_eq!(back.to_bytes().unwrap(), bytes);
        }
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let mut v = serde_json::to_value(model_with(vec![1.0])).unwrap();
        v.as_object_mut().unwrap().insert("extra".into(), 1.into());
        let e = document::decode::<Model>(
            Path::new("m.json"),
            v.to_string().as_bytes(),
            MODEL_FORMAT,
            MODEL_VERSION,
        )
        .unwrap_err();
        assert!(e.to_string().contains("extra"), "{e}");
    }

    #[test]
    fn head_limits_are_validated() {
        let mut m = model_with(vec![1.0]);
        m.head = ActionHead::TanhGaussianMean {
            low: vec![2.0],
            high: vec![1.0],
        };
        assert!(
            matches!(m.validate(), Err(ModelError::InvalidValue { field, .. }) if field == "head.low[0]")
        );
    }
}
