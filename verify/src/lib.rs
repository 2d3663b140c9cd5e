//! `gpo-verify`: MCAP step logs, replay equivalence and (to come) bound certification for exported controllers.
//!
//! - [`log`]: the `/gpo/step` MCAP format, its writer, and a reader that
//!   verifies CRCs before it parses and never panics on a damaged file.
//! - [`replay`]: runs a log through [`gpo_export::interp::Interpreter`] or a
//!   generated crate and reports the first divergence.

pub mod log;
pub mod replay;
