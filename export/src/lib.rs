//! `gpo-export`: freezes a trained learner into `model.json` and generates a `no_std` controller crate from it.
//!
//! - [`network`]: the layer list checkpoints embed (`Layer`, `Network`).
//! - [`checkpoint`]: the part of `checkpoint.json` export reads.
//! - [`model`]: `model.json`, the frozen learner.
//! - [`freeze`](mod@freeze): checkpoint → model (fold constants and the normaliser, drop guider and critic).
//! - [`interp`]: runs a model through the `gpo-runtime` kernels, bit-identical to generated code.
//! - [`reference`](mod@reference): an independent f64 forward pass for tolerance checks.
//! - [`codegen`]: model → crate; [`report`]: flash, RAM, MACs.
//! - [`onnx`]: ONNX import and export; [`nnet`]: `.nnet` import.
//! - [`quantize`](mod@quantize): model → int8 [`qmodel`] (`qmodel.json`),
//!   run on the host by [`qinterp`] in `gpo_runtime::quant`'s arithmetic.
//!
//! A model built in code (a trained one comes from [`freeze::freeze_file`]
//! on a checkpoint), run through the interpreter and generated as a crate:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use gpo_export::codegen::{self, CodegenOptions, RuntimeDep};
//! use gpo_export::interp::{Action, Interpreter};
//! use gpo_export::model::{ActionHead, Model, Provenance};
//! use gpo_export::network::Layer;
//!
//! // obs (2) → dense 2×2 → tanh → dense 1×2 → tanh-squashed action in [-2, 2].
//! let provenance = Provenance {
//!     checkpoint_sha256: "0".repeat(64),
//!     task: "example".into(),
//!     algo: "gpo-clip".into(),
//!     seed: 0,
//!     env_steps: 0,
//! };
//! let layers = vec![
//!     Layer::Dense { weight: vec![vec![0.5, -0.25], vec![1.0, 0.0]], bias: vec![0.0, 0.1] },
//!     Layer::Tanh,
//!     Layer::Dense { weight: vec![vec![1.0, -1.0]], bias: vec![0.0] },
//! ];
//! let head = ActionHead::TanhGaussianMean { low: vec![-2.0], high: vec![2.0] };
//! let model = Model::new(provenance, 2, layers, head);
//!
//! let mut interp = Interpreter::new(&model)?;
//! let Action::Continuous(a) = interp.act(&[0.3, -0.7])? else { unreachable!() };
//! assert!(a[0] > -2.0 && a[0] < 2.0);
//!
//! let opts = CodegenOptions {
//!     crate_name: "my-controller".into(),
//!     runtime: RuntimeDep::Version("0.1".into()),
//! };
//! let generated = codegen::generate(&model, &opts)?;
//! assert!(generated.files.iter().any(|(p, _)| p.ends_with("src/lib.rs")));
//! assert_eq!(generated.report.macs, 2 * 2 + 2);
//! // codegen::write("my-controller".as_ref(), &generated, false)? puts it on disk.
//! # Ok(()) }
//! ```

pub mod checkpoint;
pub mod codegen;
pub mod document;
mod error;
pub mod freeze;
pub mod interp;
pub mod m4f;
pub mod mcu_cost;
pub mod model;
pub mod network;
pub mod nnet;
pub mod onnx;
pub mod output;
pub mod qinterp;
pub mod qmodel;
pub mod quantize;
pub mod reference;
pub mod report;
pub mod temporaries;

pub use error::{ExportError, ModelError, Result};
