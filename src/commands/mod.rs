//! One module per `gpo` subcommand.

pub mod export;
pub mod train;
