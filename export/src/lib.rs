//! `gpo-export`: freezes a trained learner into `model.json` and generates a `no_std` controller crate from it.
//!
//! - [`network`]: the layer list checkpoints embed (`Layer`, `Network`).
//! - [`checkpoint`]: the part of `checkpoint.json` export reads.
//! - [`model`]: `model.json`, the frozen learner.
//! - [`freeze`](mod@freeze): checkpoint → model (fold constants and the normaliser, drop guider and critic).
//! - [`interp`]: runs a model through the `gpo-runtime` kernels, bit-identical to generated code.
//! - [`reference`](mod@reference): an independent f64 forward pass for tolerance checks.
//! - [`codegen`]: model → crate; [`report`]: flash, RAM, MACs.
//!
//! ```no_run
//! # fn main() -> gpo_export::Result<()> {
//! use gpo_export::codegen::{self, CodegenOptions, RuntimeDep};
//! let model = gpo_export::freeze::freeze_file("run/checkpoint.json".as_ref())?;
//! let opts = CodegenOptions { crate_name: "my-controller".into(), runtime: RuntimeDep::Version("0.1".into()) };
//! let generated = codegen::generate(&model, &opts)?;
//! println!("{}", generated.report);
//! codegen::write("my-controller".as_ref(), &generated, false)?;
//! # Ok(()) }
//! ```

pub mod checkpoint;
pub mod codegen;
pub mod document;
mod error;
pub mod freeze;
pub mod interp;
pub mod model;
pub mod network;
pub mod output;
pub mod reference;
pub mod report;

pub use error::{ExportError, ModelError, Result};
