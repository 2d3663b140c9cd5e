//! `gpo-verify`: MCAP step logs, replay equivalence and action-bound certification for exported controllers.
//!
//! - [`log`]: the `/gpo/step` MCAP format, its writer, a reader that
//!   verifies CRCs before it parses and never panics on a damaged file,
//!   index-based reading, and ROS 2 bags.
//! - [`replay`]: runs a log through [`gpo_export::interp::Interpreter`] or a
//!   generated crate and reports the first divergence.
//! - [`bounds`]: certifies that an action stays within its limits over an
//!   observation box (IBP, linear bounds, the clarabel LP with a dual-rigorous
//!   optimum, branch and bound, counterexample search), output properties
//!   (`c·y ≤ d`, "the chosen action stays k") and VNNLIB queries answered
//!   sat/unsat/unknown ([`bounds::query`], [`bounds::vnnlib`]), `spec.toml`
//!   and `certificate.json`.
//! - [`firmware`]: builds Cortex-M4F firmware, runs it in QEMU, reads its
//!   output and its ELF (sizes, panic symbols).

//!
//! A log written, read back, replayed bit-exactly, and an action bound proved:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use gpo_export::interp::Interpreter;
//! use gpo_export::model::{ActionHead, Model, Provenance};
//! use gpo_export::network::Layer;
//! use gpo_verify::bounds::{certify, Options, Property, Status};
//! use gpo_verify::log::{read_log, ActionKind, Compression, Driving, Encoding, LogMeta, LogWriter, Reference, Step, WriterOptions};
//! use gpo_verify::replay::{replay, InterpreterController, Tolerance};
//!
//! let provenance = Provenance {
//!     checkpoint_sha256: "0".repeat(64), task: "example".into(), algo: "ppo".into(), seed: 0, env_steps: 0,
//! };
//! let layers = vec![Layer::Dense { weight: vec![vec![0.5, -0.5]], bias: vec![0.0] }];
//! let model = Model::new(provenance, 2, layers, ActionHead::TanhGaussianMean { low: vec![-1.0], high: vec![1.0] });
//!
//! // A bit-exact reference log of the model acting on a few observations.
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("run.mcap");
//! let meta = LogMeta {
//!     model_sha256: model.sha256()?, task: "example".into(), seed: 0, obs_dim: 2, action_dim: 1,
//!     state_dim: None, action: ActionKind::Continuous, reference: Reference::BitExact,
//!     driving: Driving::Deterministic, dt: 0.02, writer: "doc example".into(), source: "the interpreter".into(),
//! };
//! let opts = WriterOptions { encoding: Encoding::Binary, compression: Compression::Zstd, overwrite: false };
//! let mut log = LogWriter::create(&path, &meta, opts)?;
//! let mut interp = Interpreter::new(&model)?;
//! for t in 0..5u64 {
//!     let obs = vec![t as f32 * 0.1, -0.2];
//!     let action = interp.act(&obs)?.to_vec();
//!     log.write(&Step { log_time: t * 20_000_000, episode: 0, step: t, obs, action,
//!                       applied: None, state: None, reward: None, done: None })?;
//! }
//! log.finish()?;
//!
//! let read = read_log(&path)?;
//! let mut ctrl = InterpreterController::new(&model, "model.json")?;
//! let report = replay(&read.steps, Some(&read.meta.model_sha256), &mut ctrl, Tolerance::Exact)?;
//! assert!(report.passed && report.steps == 5);
//!
//! // |0.5·x0 − 0.5·x1| ≤ 0.5 on the unit box, so the action stays within tanh(0.5) ≈ 0.4621.
//! let p = Property {
//!     name: "action 0".into(), action: 0, low: -0.47, high: 0.47,
//!     obs_low: vec![-0.5, -0.5], obs_high: vec![0.5, 0.5], required: true,
//! };
//! let result = certify(&model, &p, &Options::default())?;
//! assert!(matches!(result.status, Status::Certified { .. }));
//! # Ok(()) }
//! ```

pub mod bounds;
pub mod error;
pub mod firmware;
pub mod log;
pub mod replay;

pub use error::{Result, UnknownName, VerifyError};
