//! Float model → int8 model: per-output-channel symmetric weights, symmetric activations whose scales come from calibration observations, activation and head tables made with the f32 runtime functions.
//!
//! Conventions (TFLite/CMSIS-NN's, so figures compare):
//!
//! - weight row `o`: `s_w[o] = max_i |w[o][i]| / 127`, `q = round(w / s_w[o])`;
//! - activation scales: `s = max |v| / 127` over the calibration set, per
//!   stage (the normalised input, each dense output, each activation's
//!   output); a value beyond the calibrated range saturates at ±127/−128;
//! - bias: `round(b / (s_in·s_w[o]))` in int32; requantisation multiplier
//!   `M = s_in·s_w[o] / s_out` as a Q31 mantissa and a power of two;
//! - an activation: `table[q] = round(f(q·s_in) / s_out)` with `f` the
//!   runtime's f32 function; the head: `table[q] = head(q·s_in)`, the f32
//!   head, so every action is inside the limits.
//!
//! Feed-forward models (a leading normaliser, dense layers, activations),
//! on the current observation or on a history window (quantised as the
//! memoryless model over its window, [`Model::windowed`]); GRU cells are
//! refused by name.

use gpo_runtime::activation::Activation;
use gpo_runtime::dense::dense_row;
use gpo_runtime::head::{gaussian_mean_value, tanh_gaussian_mean_value};
use gpo_runtime::normalize::normalize_value;
use gpo_runtime::quant::round_to_i8;

use crate::error::{ExportError, ModelError, Result};
use crate::model::{ActionHead, Model};
use crate::network::Layer;
use crate::qmodel::{
    Calibration, QHead, QInput, QLayer, QModel, QMODEL_FORMAT, QMODEL_VERSION, TABLE_LEN,
};

/// Calibration observations for a box `[low, high]` (one entry per
/// observation dimension): every corner while there are at most 2¹⁰ of them
/// (a first layer's extremes are at corners), then `draws` uniform points
/// from a ChaCha8 stream seeded with `seed`.
pub fn box_observations(low: &[f32], high: &[f32], draws: usize, seed: u64) -> Vec<Vec<f32>> {
    use rand::{Rng, SeedableRng};
    let d = low.len().min(high.len());
    let mut out = Vec::new();
    if d <= 10 {
        for mask in 0u32..(1 << d) {
            out.push(
                (0..d)
                    .map(|i| if mask >> i & 1 == 1 { high[i] } else { low[i] })
                    .collect(),
            );
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..draws {
        out.push(
            (0..d)
                .map(|i| {
                    let t: f32 = rng.gen();
                    low[i] + (high[i] - low[i]) * t
                })
                .collect(),
        );
    }
    out
}

/// One stage of the float network as the quantiser walks it.
enum Stage<'a> {
    Dense {
        weight: &'a [Vec<f32>],
        bias: &'a [f32],
    },
    Act(Activation),
}

/// Quantises `model` with scales set by `observations`: what its layers
/// read, in raw task units — observations (`obs_dim` long) or, for a
/// history model, windows (`k·obs_dim`, oldest first; [`windows`] makes
/// them from episodes). `source` says what they were, for the document.
pub fn quantize(model: &Model, observations: &[Vec<f32>], source: &str) -> Result<QModel> {
    model.validate().map_err(ExportError::Model)?;
    let mut q = quantize_flat(&model.windowed(), model.sha256()?, observations, source)?;
    q.history = model.history;
    q.obs_dim = model.obs_dim;
    q.obs_names = model.obs_names.clone();
    q.validate().map_err(ExportError::Model)?;
    Ok(q)
}

/// The windows a history controller with window `k` holds along
/// `observations` (each `n` long; `starts[t]`: step `t` begins an episode,
/// so its window repeats it, as `gpo_runtime::history` pads), one per step;
/// with `k = 1`, the observations themselves.
pub fn windows(observations: &[Vec<f32>], starts: &[bool], k: usize) -> Vec<Vec<f32>> {
    let Some(n) = observations.first().map(Vec::len) else {
        return Vec::new();
    };
    let mut w = vec![0f32; k.max(1) * n];
    let mut out = Vec::with_capacity(observations.len());
    for (t, o) in observations.iter().enumerate() {
        let fresh = t == 0 || starts.get(t).copied().unwrap_or(false);
        gpo_runtime::history::push_slice(&mut w, o, fresh);
        out.push(w.clone());
    }
    out
}

/// [`quantize`] for a memoryless model; `float_sha256` names the model the
/// document says it came from.
fn quantize_flat(
    model: &Model,
    float_sha256: String,
    observations: &[Vec<f32>],
    source: &str,
) -> Result<QModel> {
    let invalid = ExportError::Model;
    let unsupported = |field: String, reason: &str| {
        invalid(ModelError::Unsupported {
            field,
            reason: reason.into(),
        })
    };
    if observations.is_empty() {
        return Err(invalid(ModelError::InvalidValue {
            field: "calibration".into(),
            value: "0 observations".into(),
            reason: "the scales need at least one observation".into(),
        }));
    }
    for (k, o) in observations.iter().enumerate() {
        if o.len() != model.obs_dim {
            return Err(invalid(ModelError::DimMismatch {
                field: format!("calibration[{k}]"),
                expected: model.obs_dim,
                got: o.len(),
            }));
        }
        if let Some((i, v)) = o.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(ModelError::NonFinite {
                field: format!("calibration[{k}][{i}]"),
                value: f64::from(*v),
            }));
        }
    }

    // The leading normaliser folds into the input; the rest are stages.
    let (norm, rest) = match model.layers.split_first() {
        Some((
            Layer::Normalize {
                mean,
                inv_std,
                clip,
            },
            rest,
        )) => (Some((mean, inv_std, clip.unwrap_or(f32::INFINITY))), rest),
        _ => (None, &model.layers[..]),
    };
    let mut stages = Vec::new();
    for (k, layer) in rest.iter().enumerate() {
        let k = k + usize::from(norm.is_some());
        match layer {
            Layer::Dense { weight, bias } => stages.push(Stage::Dense { weight, bias }),
            Layer::Gru { .. } => {
                return Err(unsupported(
                    format!("layers[{k}]"),
                    "int8 export supports feed-forward models; a GRU cell is not quantised yet",
                ))
            }
            Layer::Normalize { .. } => {
                return Err(unsupported(
                    format!("layers[{k}]"),
                    "a normaliser is folded into the input only as the first layer",
                ))
            }
            other => match other.activation() {
                Some(Activation::Identity) => {}
                Some(f) => stages.push(Stage::Act(f)),
                None => {
                    return Err(unsupported(
                        format!("layers[{k}]"),
                        "not a layer int8 export knows",
                    ))
                }
            },
        }
    }
    if !matches!(stages.last(), Some(Stage::Dense { .. })) {
        return Err(unsupported(
            "layers".into(),
            "int8 export needs a dense layer before the head",
        ));
    }

    // Calibration: the largest |value| at every stage's output, in f32 with
    // the runtime's functions.
    let normalise = |x: &[f32]| -> Vec<f32> {
        match norm {
            Some((mean, inv_std, limit)) => x
                .iter()
                .zip(mean.iter().zip(inv_std.iter()))
                .map(|(v, (m, s))| normalize_value(*v, *m, *s, limit))
                .collect(),
            None => x.to_vec(),
        }
    };
    let mut input_max = 0f32;
    let mut stage_max = vec![0f32; stages.len()];
    for o in observations {
        let mut v = normalise(o);
        input_max = v.iter().fold(input_max, |m, x| m.max(x.abs()));
        for (s, m) in stages.iter().zip(stage_max.iter_mut()) {
            v = match s {
                Stage::Dense { weight, bias } => weight
                    .iter()
                    .zip(bias.iter())
                    .map(|(row, b)| dense_row(*b, row, &v))
                    .collect(),
                Stage::Act(f) => v.iter().map(|x| f.apply(*x)).collect(),
            };
            *m = v.iter().fold(*m, |m, x| m.max(x.abs()));
        }
    }
    let scale_of = |max: f32| {
        if max > 0.0 && max.is_finite() {
            max / 127.0
        } else {
            1.0
        }
    };

    let s_in = scale_of(input_max);
    let input = match norm {
        Some((mean, inv_std, _)) => QInput {
            a: inv_std.iter().map(|s| s / s_in).collect(),
            c: mean
                .iter()
                .zip(inv_std.iter())
                .map(|(m, s)| -m * s / s_in)
                .collect(),
            scale: s_in,
        },
        None => QInput {
            a: vec![1.0 / s_in; model.obs_dim],
            c: vec![0.0; model.obs_dim],
            scale: s_in,
        },
    };
    let mut layers = Vec::with_capacity(stages.len());
    let mut scale = s_in;
    for (s, max) in stages.iter().zip(&stage_max) {
        let s_out = scale_of(*max);
        layers.push(match s {
            Stage::Dense { weight, bias } => dense(weight, bias, scale, s_out),
            Stage::Act(f) => {
                let exact = |k: usize| f.apply((k as f32 - 128.0) * scale);
                let table: Vec<i8> = (0..TABLE_LEN)
                    .map(|k| round_to_i8(exact(k) / s_out))
                    .collect();
                let max_error = table
                    .iter()
                    .enumerate()
                    .map(|(k, q)| (f64::from(*q) * f64::from(s_out) - f64::from(exact(k))).abs())
                    .fold(0.0, f64::max);
                QLayer::Table {
                    function: function_name(*f),
                    table,
                    scale: s_out,
                    max_error,
                }
            }
        });
        scale = s_out;
    }

    let value = |k: usize| (k as f32 - 128.0) * scale;
    let head = match &model.head {
        ActionHead::CategoricalArgmax { actions } => QHead::Argmax { actions: *actions },
        ActionHead::TanhGaussianMean { low, high } => QHead::Tables {
            head: "tanh_gaussian_mean".into(),
            tables: (0..low.len())
                .map(|a| {
                    (0..TABLE_LEN)
                        .map(|k| tanh_gaussian_mean_value(value(k), low[a], high[a]))
                        .collect()
                })
                .collect(),
            low: low.clone(),
            high: high.clone(),
        },
        ActionHead::GaussianMean { low, high } => QHead::Tables {
            head: "gaussian_mean".into(),
            tables: (0..low.len())
                .map(|a| {
                    (0..TABLE_LEN)
                        .map(|k| gaussian_mean_value(value(k), low[a], high[a]))
                        .collect()
                })
                .collect(),
            low: low.clone(),
            high: high.clone(),
        },
        ActionHead::Identity { outputs } => QHead::Tables {
            head: "identity".into(),
            tables: vec![(0..TABLE_LEN).map(value).collect(); *outputs],
            low: Vec::new(),
            high: Vec::new(),
        },
    };
    let q = QModel {
        format: QMODEL_FORMAT.into(),
        version: QMODEL_VERSION,
        provenance: model.provenance.clone(),
        float_sha256,
        obs_dim: model.obs_dim,
        history: None,
        input,
        layers,
        head,
        calibration: Calibration {
            source: source.into(),
            observations: observations.len(),
        },
        obs_names: model.obs_names.clone(),
        action_names: model.action_names.clone(),
    };
    q.validate().map_err(invalid)?;
    Ok(q)
}

/// One dense layer: weights per output channel, biases and multipliers for
/// input scale `s_in` and output scale `s_out`.
fn dense(weight: &[Vec<f32>], bias: &[f32], s_in: f32, s_out: f32) -> QLayer {
    let mut w = Vec::with_capacity(weight.len());
    let (mut b, mut m0, mut shift) = (Vec::new(), Vec::new(), Vec::new());
    for (row, bo) in weight.iter().zip(bias) {
        let max = row.iter().fold(0f32, |m, v| m.max(v.abs()));
        let s_w = if max > 0.0 {
            f64::from(max) / 127.0
        } else {
            1.0
        };
        w.push(
            row.iter()
                .map(|v| (f64::from(*v) / s_w).round().clamp(-127.0, 127.0) as i8)
                .collect(),
        );
        let unit = f64::from(s_in) * s_w;
        // Large enough to matter only for a tiny input scale; clamped where
        // it would not fit (the row then saturates, as the float would be far
        // outside the calibrated range).
        b.push((f64::from(*bo) / unit).round().clamp(-1e9, 1e9) as i32);
        let (m, e) = q31(unit / f64::from(s_out));
        m0.push(m);
        shift.push(e);
    }
    QLayer::Dense {
        weight: w,
        bias: b,
        multiplier: m0,
        shift,
        scale: s_out,
    }
}

/// `m` as a Q31 mantissa in `[2³⁰, 2³¹)` and a power of two (`m = m0·2^(shift−31)`),
/// `(0, 0)` for zero or a value below 2⁻³².
fn q31(m: f64) -> (i32, i8) {
    if m.is_nan() || m <= 0.0 || m.is_infinite() {
        return (0, 0);
    }
    let mut e = m.log2().floor() as i32 + 1;
    let mut f = m / 2f64.powi(e);
    // f in [0.5, 1) up to the log's rounding.
    if f >= 1.0 {
        f /= 2.0;
        e += 1;
    } else if f < 0.5 {
        f *= 2.0;
        e -= 1;
    }
    let mut q = (f * 2f64.powi(31)).round() as i64;
    if q == 1 << 31 {
        q = 1 << 30;
        e += 1;
    }
    if e < -31 {
        return (0, 0);
    }
    (q as i32, e.min(30) as i8)
}

fn function_name(f: Activation) -> String {
    match f {
        Activation::Relu => "relu".into(),
        Activation::LeakyRelu(a) => format!("leaky_relu({a})"),
        Activation::Tanh => "tanh".into(),
        Activation::Sigmoid => "sigmoid".into(),
        Activation::Silu => "silu".into(),
        Activation::Elu(a) => format!("elu({a})"),
        Activation::Identity => "identity".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn q31_round_trips_multipliers() {
        for m in [0.75, 0.5, 0.999_999_999, 1.0, 3.0, 1e-5, 0.123_456] {
            let (m0, e) = q31(m);
            let back = f64::from(m0) * 2f64.powi(i32::from(e) - 31);
            assert!((back / m - 1.0).abs() < 1e-9, "{m}: {m0} {e}");
            assert!((1 << 30..=i32::MAX).contains(&m0));
        }
        assert_eq!(q31(0.0), (0, 0));
        assert_eq!(q31(1e-12), (0, 0));
    }
}
