//! The export report: flash (weight bytes), RAM and multiply-accumulates per inference.

use std::fmt;

use serde::Serialize;

use crate::error::ModelError;
use crate::model::Model;
use crate::network::Layer;

/// One layer's figures.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LayerReport {
    /// Index in `model.layers`.
    pub index: usize,
    /// Layer `type`.
    pub kind: &'static str,
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// Stored `f32` parameters.
    pub params: usize,
    /// Multiply-accumulates per inference.
    pub macs: usize,
}

/// Resource figures of a generated controller.
///
/// - `weight_bytes`: every stored `f32` (weights, biases, normaliser, action
///   limits), the `static` data that goes to flash.
/// - `activation_bytes`: the widest pair of buffers alive at once (a layer's
///   input and output); activations run in place. An upper bound on what
///   `act` keeps on the stack for data, before the compiler overlaps locals.
/// - `state_bytes`: recurrent state kept in the `Controller` (RAM for its life).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ExportReport {
    /// Per layer.
    pub layers: Vec<LayerReport>,
    /// Flash for parameters.
    pub weight_bytes: usize,
    /// Stack for activation buffers.
    pub activation_bytes: usize,
    /// RAM for recurrent state.
    pub state_bytes: usize,
    /// `activation_bytes + state_bytes`.
    pub ram_bytes: usize,
    /// Multiply-accumulates per inference.
    pub macs: usize,
}

impl ExportReport {
    /// Figures for a model (validated first).
    pub fn new(model: &Model) -> Result<Self, ModelError> {
        let shape = model.validate()?;
        let layers: Vec<LayerReport> = model
            .layers
            .iter()
            .enumerate()
            .map(|(i, l)| LayerReport {
                index: i,
                kind: l.type_name(),
                in_dim: shape.layer_inputs[i],
                out_dim: shape.layer_outputs[i],
                params: l.params(),
                macs: l.macs(shape.layer_inputs[i]),
            })
            .collect();
        let limits = model
            .head
            .limits()
            .map_or(0, |(lo, hi)| lo.len() + hi.len());
        let weight_bytes = 4 * (layers.iter().map(|l| l.params).sum::<usize>() + limits);
        let activation_bytes = 4 * model
            .layers
            .iter()
            .zip(&layers)
            .filter(|(l, _)| matches!(l, Layer::Dense { .. } | Layer::Normalize { .. }))
            .map(|(_, r)| r.in_dim + r.out_dim)
            .max()
            .unwrap_or(model.obs_dim);
        let state_bytes = 4 * model
            .layers
            .iter()
            .filter_map(Layer::gru_hidden)
            .sum::<usize>();
        Ok(ExportReport {
            macs: layers.iter().map(|l| l.macs).sum(),
            layers,
            weight_bytes,
            activation_bytes,
            state_bytes,
            ram_bytes: activation_bytes + state_bytes,
        })
    }
}

impl fmt::Display for ExportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:>5}  {:<10} {:>6} {:>6} {:>8} {:>8}",
            "layer", "type", "in", "out", "params", "MACs"
        )?;
        for l in &self.layers {
            writeln!(
                f,
                "{:>5}  {:<10} {:>6} {:>6} {:>8} {:>8}",
                l.index, l.kind, l.in_dim, l.out_dim, l.params, l.macs
            )?;
        }
        writeln!(f, "flash (weights): {} bytes", self.weight_bytes)?;
        writeln!(
            f,
            "RAM: {} bytes ({} activation buffers + {} recurrent state)",
            self.ram_bytes, self.activation_bytes, self.state_bytes
        )?;
        write!(f, "MACs per inference: {}", self.macs)
    }
}
