//! gpo-verify's integration tests, one module a concern, in one test binary.
//!
//! One binary instead of one per file (each would link clarabel and the MCAP
//! stack on its own). Run one concern with its module name as the filter:
//! `cargo test -p gpo-verify --test integration robustness`. `memory` stays a
//! binary of its own: it measures the process's peak RSS.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../support/mod.rs"]
mod support;

mod bounds_soundness;
mod conformance;
mod corruption;
mod history_certificates;
mod hostile_logs;
mod output_properties;
mod robustness;
