//! `run.mcap`: the step log that `gpo rollout` writes and `gpo verify replay` reads.
//!
//! One channel, [`step::TOPIC`], with `jsonschema` + `json` messages (or the
//! compact binary encoding), `log_time` in simulated nanoseconds, and a `gpo`
//! metadata record ([`meta::LogMeta`]). Readers accept both encodings.

pub mod container;
pub mod error;
pub mod indexed;
mod json_fast;
pub mod layout;
pub mod meta;
pub mod reader;
pub mod ros2;
pub mod step;
pub mod writer;

pub use container::{ReadOptions, DEFAULT_MAX_MEMORY};
pub use error::LogError;
pub use meta::{ActionKind, Driving, LogMeta, Reference};
pub use reader::{read_log, read_log_bytes, read_log_with, Log, Partial};
pub use step::Step;
pub use writer::{Compression, Encoding, LogWriter, WriterOptions};
