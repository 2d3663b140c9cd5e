//! `qmodel.json`: an int8-quantised learner in `gpo_runtime::quant`'s arithmetic, with the float model it came from and how its scales were calibrated.
//!
//! A quantised model maps a raw observation (`obs_dim` values, task units)
//! to int8 by `round(x·a + c)` per entry (`input`), through dense layers of
//! int8 weights and int32 biases with per-output requantisation and through
//! 256-entry activation tables (`layers`), to the head: argmax over the int8
//! logits, or a table of f32 actions per entry. Each `scale` is the real
//! value of one int8 step of that stage's output, which is what the tables
//! and the error analysis need.
//!
//! A history controller (`history: k`) keeps its last `k` raw observations
//! in an f32 window, oldest first, as the float one does
//! (`gpo_runtime::history`); `input` then quantises the whole window
//! (`k·obs_dim` entries) at every step, so the int8 model is exactly the
//! quantised float model over its window.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::document;
use crate::error::{ExportError, ModelError, Result};
use crate::model::{Provenance, MAX_HISTORY};

/// `format` of a quantised model document.
pub const QMODEL_FORMAT: &str = "gpo-qmodel";
/// The quantised model version this build reads and writes.
pub const QMODEL_VERSION: u64 = 1;

/// The `type`s a quantised model's layers may have.
pub const QLAYER_TYPES: [&str; 2] = ["dense", "table"];

/// Entries of an activation or head table: one per int8 value, `table[q + 128]`.
pub const TABLE_LEN: usize = 256;

/// How observations become int8: `q[i] = round_to_i8(x[i]·a[i] + c[i])`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QInput {
    /// `[obs_dim]` multipliers (the normaliser's `inv_std` over the input scale).
    pub a: Vec<f32>,
    /// `[obs_dim]` offsets (`−mean·inv_std` over the input scale).
    pub c: Vec<f32>,
    /// Real value of one int8 step of the (normalised) input.
    pub scale: f32,
}

/// One quantised layer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum QLayer {
    /// `y[o] = saturate(requantize(bias[o] + Σ_i weight[o][i]·x[i], multiplier[o], shift[o]))`.
    Dense {
        /// `[out][in]` int8 weights, symmetric per output channel.
        weight: Vec<Vec<i8>>,
        /// `[out]` int32 biases, in units of input scale × the row's weight scale.
        bias: Vec<i32>,
        /// `[out]` Q31 multiplier mantissas, in `[2³⁰, 2³¹)` (0 for a zero row).
        multiplier: Vec<i32>,
        /// `[out]` multiplier exponents, in `−31..=30`.
        shift: Vec<i8>,
        /// Real value of one int8 step of the output.
        scale: f32,
    },
    /// An activation as a table: `y = table[x + 128]`.
    Table {
        /// The f32 function it stands for (`tanh`, `relu`, …), for reports.
        function: String,
        /// [`TABLE_LEN`] int8 outputs.
        table: Vec<i8>,
        /// Real value of one int8 step of the output.
        scale: f32,
        /// Largest `|table[q]·scale − f(q·s_in)|` over all 256 inputs, `f`
        /// the runtime's f32 function and `s_in` the input's step, in f64:
        /// the table's own error, measured over every input it can get.
        max_error: f64,
    },
}

/// How the last layer's int8 output becomes the action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum QHead {
    /// Action entry `a` is `tables[a][y[a] + 128]`, made with the float
    /// model's head (`head`), so every entry is inside `[low[a], high[a]]`.
    Tables {
        /// The float head it was made with (`tanh_gaussian_mean`, `gaussian_mean`, `identity`).
        head: String,
        /// `[A][TABLE_LEN]` actions.
        tables: Vec<Vec<f32>>,
        /// Lower actuator limits, `[A]` (empty for an identity head).
        #[serde(default)]
        low: Vec<f32>,
        /// Upper actuator limits, `[A]`.
        #[serde(default)]
        high: Vec<f32>,
    },
    /// Index of the largest int8 logit, lowest on ties.
    Argmax {
        /// Number of discrete actions.
        actions: usize,
    },
}

/// Where the scales came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// What the observations were (`box [..]`, a log's path, …).
    pub source: String,
    /// How many observations set the ranges.
    pub observations: usize,
}

/// An int8-quantised learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QModel {
    /// Always [`QMODEL_FORMAT`].
    pub format: String,
    /// Always [`QMODEL_VERSION`].
    pub version: u64,
    /// The float model's provenance.
    pub provenance: Provenance,
    /// sha256 of the float `model.json` this was quantised from.
    pub float_sha256: String,
    /// Observation length, raw task units.
    pub obs_dim: usize,
    /// A history controller's window `k` (the float model's `history`):
    /// `input` and the first layer read the last `k` observations stacked
    /// oldest first (`k·obs_dim` values). Absent: the current observation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history: Option<usize>,
    /// Observation (or window) → int8, `[window·obs_dim]` entries.
    pub input: QInput,
    /// Layers from the int8 input to the head's input.
    pub layers: Vec<QLayer>,
    /// The head.
    pub head: QHead,
    /// How the scales were set.
    pub calibration: Calibration,
    /// The float model's observation names (may be empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obs_names: Vec<String>,
    /// The float model's action names (may be empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub action_names: Vec<String>,
}

/// Largest |accumulator| a dense row can reach over int8 inputs
/// (`|b| + Σ_i |w_i|·128`), for the no-wrap check.
pub fn accumulator_bound(row: &[i8], bias: i32) -> i64 {
    i64::from(bias).abs() + row.iter().map(|w| i64::from(*w).abs() * 128).sum::<i64>()
}

impl QModel {
    /// Checks every length, range and the accumulator bound; returns the
    /// action length (1 for argmax).
    pub fn validate(&self) -> std::result::Result<usize, ModelError> {
        let invalid = |field: String, value: String, reason: &str| ModelError::InvalidValue {
            field,
            value,
            reason: reason.into(),
        };
        let len = |field: String, expected: usize, got: usize| {
            if expected == got {
                Ok(())
            } else {
                Err(ModelError::DimMismatch {
                    field,
                    expected,
                    got,
                })
            }
        };
        let finite = |field: String, v: f32| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ModelError::NonFinite {
                    field,
                    value: f64::from(v),
                })
            }
        };
        if self.obs_dim == 0 {
            return Err(invalid("obs_dim".into(), "0".into(), "must be at least 1"));
        }
        if let Some(k) = self.history {
            if !(2..=MAX_HISTORY).contains(&k) {
                return Err(invalid(
                    "history".into(),
                    k.to_string(),
                    &format!(
                        "a window holds 2..={MAX_HISTORY} observations (leave it out for one)"
                    ),
                ));
            }
        }
        let input_dim = self.input_dim();
        len("input.a".into(), input_dim, self.input.a.len())?;
        len("input.c".into(), input_dim, self.input.c.len())?;
        for (i, (a, c)) in self.input.a.iter().zip(&self.input.c).enumerate() {
            finite(format!("input.a[{i}]"), *a)?;
            finite(format!("input.c[{i}]"), *c)?;
        }
        let mut width = input_dim;
        for (k, layer) in self.layers.iter().enumerate() {
            match layer {
                QLayer::Dense {
                    weight,
                    bias,
                    multiplier,
                    shift,
                    scale,
                } => {
                    let out = bias.len();
                    if out == 0 {
                        return Err(invalid(
                            format!("layers[{k}].bias"),
                            "[]".into(),
                            "a dense layer needs at least one output",
                        ));
                    }
                    len(format!("layers[{k}].weight"), out, weight.len())?;
                    len(format!("layers[{k}].multiplier"), out, multiplier.len())?;
                    len(format!("layers[{k}].shift"), out, shift.len())?;
                    finite(format!("layers[{k}].scale"), *scale)?;
                    for (o, row) in weight.iter().enumerate() {
                        len(format!("layers[{k}].weight[{o}]"), width, row.len())?;
                        let bound = accumulator_bound(row, bias[o]);
                        if bound > i64::from(i32::MAX) {
                            return Err(invalid(
                                format!("layers[{k}].weight[{o}]"),
                                format!("an accumulator bound of {bound}"),
                                "the int32 accumulator could wrap over int8 inputs (at most 2147483647)",
                            ));
                        }
                        let m = multiplier[o];
                        if m != 0 && !(1 << 30..=i32::MAX).contains(&m) {
                            return Err(invalid(
                                format!("layers[{k}].multiplier[{o}]"),
                                m.to_string(),
                                "a Q31 mantissa is 0 or in [2^30, 2^31)",
                            ));
                        }
                        if !(-31..=30).contains(&shift[o]) {
                            return Err(invalid(
                                format!("layers[{k}].shift[{o}]"),
                                shift[o].to_string(),
                                "a shift is in -31..=30",
                            ));
                        }
                    }
                    width = out;
                }
                QLayer::Table { table, scale, .. } => {
                    len(format!("layers[{k}].table"), TABLE_LEN, table.len())?;
                    finite(format!("layers[{k}].scale"), *scale)?;
                }
            }
        }
        match &self.head {
            QHead::Argmax { actions } => {
                len("head.actions".into(), width, *actions)?;
                Ok(1)
            }
            QHead::Tables {
                tables, low, high, ..
            } => {
                len("head.tables".into(), width, tables.len())?;
                let limited = !low.is_empty();
                if limited {
                    len("head.low".into(), width, low.len())?;
                    len("head.high".into(), width, high.len())?;
                }
                for (a, t) in tables.iter().enumerate() {
                    len(format!("head.tables[{a}]"), TABLE_LEN, t.len())?;
                    for (q, v) in t.iter().enumerate() {
                        finite(format!("head.tables[{a}][{q}]"), *v)?;
                        if limited && !(low[a]..=high[a]).contains(v) {
                            return Err(invalid(
                                format!("head.tables[{a}][{q}]"),
                                v.to_string(),
                                "an action table entry must lie inside the actuator limits",
                            ));
                        }
                    }
                }
                Ok(width)
            }
        }
    }

    /// Bytes of parameters a generated crate keeps in flash: int8 weights,
    /// int32 biases and multipliers, int8 shifts, 256-byte tables, f32 head
    /// tables and input constants.
    pub fn weight_bytes(&self) -> usize {
        let layers: usize = self
            .layers
            .iter()
            .map(|l| match l {
                QLayer::Dense { weight, bias, .. } => {
                    weight.iter().map(Vec::len).sum::<usize>() + bias.len() * 9
                }
                QLayer::Table { .. } => TABLE_LEN,
            })
            .sum();
        let head = match &self.head {
            QHead::Tables { tables, .. } => tables.len() * TABLE_LEN * 4,
            QHead::Argmax { .. } => 0,
        };
        layers + head + self.input_dim() * 8
    }

    /// Observations in the window the layers read (1 without history).
    pub fn window(&self) -> usize {
        self.history.unwrap_or(1)
    }

    /// Width of the first layer's input: `window() · obs_dim`.
    pub fn input_dim(&self) -> usize {
        self.window().saturating_mul(self.obs_dim)
    }

    /// A history model as a memoryless one over its window (`obs_dim`
    /// becomes `k·obs_dim`), as [`Model::windowed`](crate::model::Model::windowed)
    /// does for the float one: the pair certified over a stacked box.
    pub fn windowed(&self) -> QModel {
        let Some(k) = self.history else {
            return self.clone();
        };
        let mut q = self.clone();
        q.history = None;
        q.obs_dim = self.input_dim();
        q.obs_names = crate::model::window_names(&self.obs_names, k);
        q
    }

    /// The canonical bytes (what [`QModel::save`] writes).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        document::encode(self).map_err(|e| ExportError::Json {
            path: "<qmodel>".into(),
            field: ".".into(),
            message: e.to_string(),
        })
    }

    /// Reads and validates `qmodel.json`.
    pub fn load(path: &Path) -> Result<QModel> {
        let (model, _): (QModel, _) = document::read(path, QMODEL_FORMAT, QMODEL_VERSION)?;
        model
            .validate()
            .map_err(|e| ExportError::invalid(path, e))?;
        Ok(model)
    }

    /// Validates and writes `qmodel.json` atomically.
    pub fn save(&self, path: &Path, overwrite: bool) -> Result<()> {
        self.validate().map_err(|e| ExportError::invalid(path, e))?;
        crate::output::write_file(path, &self.to_bytes()?, overwrite)
    }
}
