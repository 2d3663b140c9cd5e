//! One module per `gpo` subcommand.

pub mod export;
pub mod rollout;
pub mod train;
pub mod verify;
