//! Networks with hand-written batched forward and backward passes on nalgebra.
//!
//! Batches are matrices with one sample per **column**: an input batch is
//! `[in_dim, B]`, an output batch `[out_dim, B]`. Training runs in f64; the
//! export rounds weights to f32 once (see [`mlp::Mlp::to_network`]).

pub mod act;
pub mod mlp;
pub mod param;

pub use act::Act;
pub use mlp::Mlp;
pub use param::Param;
