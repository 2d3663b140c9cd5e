//! Cortex-M4F cost model: instructions per layer and stack of a generated controller's `act`, calibrated against QEMU.
//!
//! Instruction counts follow the code `gpo-runtime` compiles to (release,
//! `thumbv7em-none-eabihf`): a dense layer costs one `vldr` and one `vmla`
//! per weight in the portable build (one `vmla` plus an eighth of a `vldmia`
//! with the runtime's `arm-asm` feature), plus per-input and per-block
//! overheads; activations cost a fixed count per element. The constants were
//! read off the disassembly and then set so that the four golden fixtures'
//! totals match QEMU's `-icount` counts; `tests/integration/firmware_qemu.rs` checks
//! every fixture's estimate against its measurement (within 15 %) in both
//! builds, so a runtime change that moves the counts moves this model too.
//! Counts are instructions, not cycles: `vdiv` (in every tanh) takes 14
//! cycles, flash wait states add more.

use gpo_runtime::activation::Activation;
use gpo_runtime::dense::{blocks, LANES};
use serde::Serialize;

use crate::model::{ActionHead, Model, Shape};
use crate::network::Layer;

/// Which build of `gpo-runtime` the estimate is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Build {
    /// Default features: portable Rust.
    Portable,
    /// Feature `arm-asm`: the 16-output dense block in inline assembly.
    ArmAsm,
}

/// Instructions of a dense map `inputs → outputs` (no activation).
fn dense(inputs: usize, outputs: usize, build: Build) -> f64 {
    let (i, mut total) = (inputs as f64, 0.0);
    for width in blocks(outputs) {
        let l = width as f64;
        total += if build == Build::ArmAsm && width == LANES {
            // vpush/vpop, bias vldmia, vstmia, setup; per input two weight
            // vldmia, one x vldmia, subs/bne; one vmla per weight.
            14.0 + i * (5.0 + l)
        } else {
            // Bias loads and result stores, setup; per input one x vldr and
            // the loop (unrolled by two); one vldr + one vmla per weight.
            2.0 * l + 10.0 + i * (3.5 + 2.0 * l)
        };
    }
    total
}

/// Instructions of `f` on one element, including its load and store.
fn activation(f: Activation) -> f64 {
    const TANH: f64 = 27.0;
    match f {
        Activation::Relu => 6.0,
        Activation::LeakyRelu(_) => 7.0,
        Activation::Tanh => TANH,
        Activation::Sigmoid => TANH + 3.0,
        Activation::Silu => TANH + 4.0,
        // Half the inputs negative is the estimate's assumption.
        Activation::Elu(_) => 5.0 + 0.5 * (TANH + 6.0),
        Activation::Identity => 0.0,
    }
}

/// Instructions per layer of `act` (in `model.layers` order; an activation
/// fused into the dense layer before it is counted on its own line), plus
/// the head and the fixed call overhead as the last two entries.
pub fn instructions(model: &Model, shape: &Shape, build: Build) -> Vec<f64> {
    let mut out: Vec<f64> = model
        .layers
        .iter()
        .enumerate()
        .map(|(k, layer)| {
            let (din, dout) = (shape.layer_inputs[k], shape.layer_outputs[k]);
            match layer {
                Layer::Dense { .. } => dense(din, dout, build),
                Layer::Normalize { .. } => 12.0 * din as f64,
                Layer::Gru { .. } => {
                    // Two dense maps of 3H outputs, then per unit two
                    // sigmoids, a tanh and the blend.
                    let h = dout;
                    dense(din, 3 * h, build)
                        + dense(h, 3 * h, build)
                        + h as f64 * (3.0 * activation(Activation::Tanh) + 10.0)
                }
                other => other.activation().map_or(0.0, activation) * dout as f64,
            }
        })
        .collect();
    let a = model.head.input_dim() as f64;
    out.push(match model.head {
        ActionHead::TanhGaussianMean { .. } => a * (activation(Activation::Tanh) + 16.0),
        ActionHead::GaussianMean { .. } => a * 12.0,
        ActionHead::CategoricalArgmax { .. } => a * 6.0 + 4.0,
        ActionHead::Identity { .. } => a * 2.0,
    });
    // Prologue and epilogue, clearing the buffers (`__aeabi_memclr4`).
    let buffers: usize = shape.layer_outputs.iter().sum();
    out.push(40.0 + 0.6 * buffers as f64);
    out
}

/// Bytes of stack `act` may use: every layer's output buffer and the GRU's
/// two gate buffers (`2·3H` values), as if none overlapped, plus the saved
/// registers and the call (256 B; 104 B more for `arm-asm`'s `vpush`).
/// `tests/integration/firmware_qemu.rs` checks that the painted high-water mark stays
/// below it.
pub fn stack_bytes(model: &Model, shape: &Shape, build: Build) -> usize {
    let buffers: usize = model
        .layers
        .iter()
        .enumerate()
        .map(|(k, layer)| match layer {
            Layer::Gru { .. } => 6 * shape.layer_outputs[k],
            Layer::Dense { .. } | Layer::Normalize { .. } => shape.layer_outputs[k],
            _ => 0,
        })
        .sum();
    4 * buffers
        + 256
        + match build {
            Build::Portable => 0,
            Build::ArmAsm => 104,
        }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_costs_by_hand() {
        // 8 → 64: four blocks of 16. Portable: 2·16 + 10 per block, and per
        // input 3.5 + 2·16; arm-asm: 14 per block and 5 + 16 per input.
        assert_eq!(dense(8, 64, Build::Portable), 4.0 * (42.0 + 8.0 * 35.5));
        assert_eq!(dense(8, 64, Build::ArmAsm), 4.0 * (14.0 + 8.0 * 21.0));
        // 8 → 6: blocks of 4 and 2, portable in both builds.
        let six = (18.0 + 8.0 * 11.5) + (14.0 + 8.0 * 7.5);
        assert_eq!(dense(8, 6, Build::Portable), six);
        assert_eq!(dense(8, 6, Build::ArmAsm), six);
    }

    #[test]
    fn stack_counts_every_buffer_and_the_gru_gates() {
        let model = Model::new(
            crate::model::Provenance {
                checkpoint_sha256: "0".repeat(64),
                task: "t".into(),
                algo: "a".into(),
                seed: 0,
                env_steps: 0,
            },
            2,
            vec![
                Layer::Dense {
                    weight: vec![vec![0.5, -0.5]; 3],
                    bias: vec![0.0; 3],
                },
                Layer::Tanh,
                Layer::Gru {
                    weight_ih: vec![vec![0.1; 3]; 6],
                    weight_hh: vec![vec![0.1; 2]; 6],
                    bias_ih: vec![0.0; 6],
                    bias_hh: vec![0.0; 6],
                },
            ],
            ActionHead::CategoricalArgmax { actions: 2 },
        );
        let shape = model.validate().unwrap();
        // Dense output 3 values, GRU gates 2·3·2 = 12: 60 bytes.
        assert_eq!(stack_bytes(&model, &shape, Build::Portable), 60 + 256);
        assert_eq!(stack_bytes(&model, &shape, Build::ArmAsm), 60 + 256 + 104);
        let est = instructions(&model, &shape, Build::Portable);
        assert_eq!(est.len(), model.layers.len() + 2);
        assert_eq!(est[1], 3.0 * 27.0, "tanh on 3 values");
    }
}
