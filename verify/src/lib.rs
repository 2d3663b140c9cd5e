//! `gpo-verify`: MCAP step logs, replay equivalence and action-bound certification for exported controllers.
//!
//! - [`log`]: the `/gpo/step` MCAP format, its writer, a reader that
//!   verifies CRCs before it parses and never panics on a damaged file,
//!   index-based reading, and ROS 2 bags.
//! - [`replay`]: runs a log through [`gpo_export::interp::Interpreter`] or a
//!   generated crate and reports the first divergence.
//! - [`bounds`]: certifies that an action stays within its limits over an
//!   observation box (IBP, linear bounds, the clarabel LP with a dual-rigorous
//!   optimum, branch and bound, counterexample search), `spec.toml` and
//!   `certificate.json`.
//! - [`firmware`]: builds Cortex-M4F firmware, runs it in QEMU, reads its
//!   output and its ELF (sizes, panic symbols).

pub mod bounds;
pub mod firmware;
pub mod log;
pub mod replay;
