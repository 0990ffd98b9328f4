//! MCAP logs of the runtime (docs/specification.md section 7): JSON channels with JSON Schemas, written by
//! a thread behind bounded queues, and the decoders replay uses.

pub mod channels;
pub mod json;
pub mod writer;

pub use writer::{LogError, LogSummary, Logger};
