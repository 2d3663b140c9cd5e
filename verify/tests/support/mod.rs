//! Helpers shared by the integration tests of gpo-verify.
pub mod raw_mcap;
