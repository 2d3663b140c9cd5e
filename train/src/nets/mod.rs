//! Networks with hand-written batched forward and backward passes on nalgebra.
//!
//! Batches are matrices with one sample per **column**: an input batch is
//! `[in_dim, B]`, an output batch `[out_dim, B]`. Parameters, gradients and
//! the optimiser's state are f64; forward and backward passes run in f32
//! ([`dense`]), the precision the exported controller runs in; the export
//! rounds weights to f32 once (see [`mlp::Mlp::to_network`]).

pub mod act;
pub mod dense;
pub mod gru;
pub mod mlp;
pub mod net;
pub mod param;
pub mod recurrent;

pub use act::Act;
pub use gru::{Gru, Seq};
pub use mlp::Mlp;
pub use net::{Net, NetCache};
pub use param::Param;
pub use recurrent::RecurrentNet;
