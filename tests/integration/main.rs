//! The command line's and the crates' integration tests, one module a concern, in one test binary.
//!
//! One binary instead of one per file: each links the whole toolkit (rapier,
//! clarabel, tract), so separate binaries cost CI minutes of linking and
//! gigabytes of disk. Run one concern with its module name as the filter:
//! `cargo test --test integration pipeline_cli`. `golden` and `cli_reference`
//! stay binaries of their own: `UPDATE_GOLDEN=1 cargo test --test golden` is
//! how fixtures are regenerated.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../support/mod.rs"]
mod support;

mod bounds_cli;
mod cartpole_learns;
mod checkpoint_resume;
mod cli_export;
mod didactic_separation;
mod firmware_qemu;
mod freeze_preserves_actions;
mod fuzz_seeds;
mod generated_vs_interpreter;
mod hostile_input;
mod interrupt_resume;
mod log_python;
mod memory_chain;
mod memory_learns;
mod newcomer_errors;
mod onnx_interop;
mod pipeline_cli;
mod replay_cli;
mod replay_recurrent;
mod replay_ros2;
mod robustness_cli;
mod slurm_sweep;
mod sweep_report;
mod train_cli;
mod train_export_e2e;
mod verify_outputs_cli;
