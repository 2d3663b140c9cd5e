//! The export report: flash (weight bytes), RAM, stack, multiply-accumulates and Cortex-M4F instructions per inference.

use std::fmt;

use serde::Serialize;

use crate::error::ModelError;
use crate::m4f::{self, Build};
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
    /// Estimated Cortex-M4F instructions, `[portable, arm-asm]` ([`m4f`]).
    pub m4f_instructions: [u64; 2],
}

/// Resource figures of a generated controller.
///
/// - `weight_bytes`: every stored `f32` (weights, biases, normaliser, action
///   limits), the `static` data that goes to flash.
/// - `activation_bytes`: the widest pair of buffers alive at once (a layer's
///   input and output); activations run in place. An upper bound on what
///   `act` keeps on the stack for data, before the compiler overlaps locals.
/// - `state_bytes`: state kept in the `Controller` (RAM for its life): GRU
///   states and a history controller's observation window.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ExportReport {
    /// Per layer.
    pub layers: Vec<LayerReport>,
    /// Flash for parameters.
    pub weight_bytes: usize,
    /// Stack for activation buffers.
    pub activation_bytes: usize,
    /// RAM for the `Controller`'s state (GRU states, observation window).
    pub state_bytes: usize,
    /// `activation_bytes + state_bytes`.
    pub ram_bytes: usize,
    /// Multiply-accumulates per inference.
    pub macs: usize,
    /// Estimated Cortex-M4F instructions for the head, `[portable, arm-asm]`.
    pub m4f_head: [u64; 2],
    /// Estimated Cortex-M4F instructions per `act` in total, `[portable, arm-asm]`.
    pub m4f_total: [u64; 2],
    /// Stack `act` may use on the Cortex-M4F, `[portable, arm-asm]` ([`m4f::stack_bytes`]).
    pub stack_bytes: [usize; 2],
}

impl ExportReport {
    /// Figures for a model (validated first).
    pub fn new(model: &Model) -> Result<Self, ModelError> {
        let shape = model.validate()?;
        let est = [Build::Portable, Build::ArmAsm].map(|b| m4f::instructions(model, &shape, b));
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
                m4f_instructions: [est[0][i], est[1][i]].map(|v| v.round() as u64),
            })
            .collect();
        let n = model.layers.len();
        let m4f_head = [est[0][n], est[1][n]].map(|v| v.round() as u64);
        let m4f_total =
            [est[0].iter().sum::<f64>(), est[1].iter().sum::<f64>()].map(|v| v.round() as u64);
        let stack_bytes =
            [Build::Portable, Build::ArmAsm].map(|b| m4f::stack_bytes(model, &shape, b));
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
            .unwrap_or(model.input_dim());
        // Recurrent state, and a history model's window (its values and the
        // `fresh` flag, padded to a word).
        let window_bytes = if model.history.is_some() {
            4 * model.input_dim() + 4
        } else {
            0
        };
        let state_bytes = 4 * model
            .layers
            .iter()
            .filter_map(Layer::gru_hidden)
            .sum::<usize>()
            + window_bytes;
        Ok(ExportReport {
            macs: layers.iter().map(|l| l.macs).sum(),
            layers,
            weight_bytes,
            activation_bytes,
            state_bytes,
            ram_bytes: activation_bytes + state_bytes,
            m4f_head,
            m4f_total,
            stack_bytes,
        })
    }
}

impl fmt::Display for ExportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:>5}  {:<10} {:>6} {:>6} {:>8} {:>8} {:>15}",
            "layer", "type", "in", "out", "params", "MACs", "M4F instr"
        )?;
        for l in &self.layers {
            writeln!(
                f,
                "{:>5}  {:<10} {:>6} {:>6} {:>8} {:>8} {:>15}",
                l.index,
                l.kind,
                l.in_dim,
                l.out_dim,
                l.params,
                l.macs,
                format!("{} / {}", l.m4f_instructions[0], l.m4f_instructions[1])
            )?;
        }
        writeln!(
            f,
            "{:>5}  {:<10} {:>6} {:>6} {:>8} {:>8} {:>15}",
            "",
            "head+call",
            "",
            "",
            "",
            "",
            format!(
                "{} / {}",
                self.m4f_total[0]
                    - self
                        .layers
                        .iter()
                        .map(|l| l.m4f_instructions[0])
                        .sum::<u64>(),
                self.m4f_total[1]
                    - self
                        .layers
                        .iter()
                        .map(|l| l.m4f_instructions[1])
                        .sum::<u64>()
            )
        )?;
        writeln!(f, "flash (weights): {} bytes", self.weight_bytes)?;
        writeln!(
            f,
            "RAM: {} bytes ({} activation buffers + {} controller state)",
            self.ram_bytes, self.activation_bytes, self.state_bytes
        )?;
        writeln!(
            f,
            "Cortex-M4F estimate (portable / arm-asm): {} / {} instructions per act, stack at most {} / {} bytes",
            self.m4f_total[0], self.m4f_total[1], self.stack_bytes[0], self.stack_bytes[1]
        )?;
        write!(f, "MACs per inference: {}", self.macs)
    }
}
