//! `gpo-verify`: MCAP step logs and replay equivalence for exported controllers (bound certification comes next).
//!
//! - [`log`]: the `/gpo/step` MCAP format, its writer, a reader that
//!   verifies CRCs before it parses and never panics on a damaged file,
//!   index-based reading, and ROS 2 bags.
//! - [`replay`]: runs a log through [`gpo_export::interp::Interpreter`] or a
//!   generated crate and reports the first divergence.

pub mod bounds;
pub mod log;
pub mod replay;
