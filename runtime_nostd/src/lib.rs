//! `gpo-runtime`: the `no_std`, allocation-free inference kernels that every GPO controller runs.
//!
//! This crate is the *specification* of inference arithmetic. The generated
//! controllers call its const-generic kernels on fixed-size arrays; the host
//! interpreter in `gpo-export` calls the slice forms of the same scalar
//! functions; `gpo-verify`'s relaxations bound these functions. All of them
//! therefore agree bit for bit on every IEEE-754 target.
//!
//! Conventions, fixed here once:
//! - Dense: `y[o] = b[o] + Σ_i w[o][i]·x[i]`, accumulated starting from
//!   `b[o]`, then `i = 0, 1, …` in order, one rounding per `+` and per `×`
//!   (Rust never fuses them into an FMA). The order between outputs is free,
//!   so [`dense`] computes blocks of outputs at once from tiled weights.
//! - Transcendentals (tanh, sigmoid, SiLU, ELU) are built from `+ − × ÷` and
//!   comparisons only ([`activation`]), so every IEEE-754 target computes the
//!   same bits and they vectorise; their errors against the exact functions
//!   are measured over every f32 and published as constants there.
//! - GRU: PyTorch's convention (ONNX `linear_before_reset = 1`), gates r, z, n.
//! - NaN: kernels propagate NaN (no kernel panics, ever); the action heads are
//!   the firewall: they always return an action inside the limits, see
//!   [`head`].
//!
//! Feature `arm-asm` (off by default; hard-float ARM only): the 16-output
//! dense block in inline assembly, loading eight weights per `vldmia`, with
//! the same `vmla.f32` arithmetic and so the same bits. Without it the crate
//! forbids `unsafe`.
//!
//! ```
//! use gpo_runtime::{dense::{dense, Dense}, activation::{activate, Activation}};
//! static LAYER: Dense<2, 1, 2> = Dense { w: [0.5, -1.0], b: [0.25] };
//! let mut y = [0.0; 1];
//! dense(&LAYER, &[2.0, 1.0], &mut y);
//! activate(&mut y, Activation::Relu);
//! assert_eq!(y, [0.25]); // 0.25 + 0.5·2 − 1·1
//! ```
#![no_std]
// Inline assembly is opt-in (feature `arm-asm`, Cortex-M only); without it
// the crate forbids `unsafe` outright.
#![cfg_attr(not(feature = "arm-asm"), forbid(unsafe_code))]
#![cfg_attr(feature = "arm-asm", deny(unsafe_code))]
#![deny(missing_docs)]

#[cfg(test)]
extern crate std;

pub mod activation;
#[cfg(all(feature = "arm-asm", target_arch = "arm", target_abi = "eabihf"))]
pub mod arm_asm;
pub mod dense;
pub mod gru;
pub mod head;
pub mod history;
pub mod normalize;
pub mod policy;
pub mod quant;

pub use policy::{first_non_finite, NonFinite, Policy};
