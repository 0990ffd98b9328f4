//! MCAP logs of the runtime (docs/specification.md section 7): JSON channels with JSON Schemas, both
//! derived from one Rust type per message, written by a thread behind bounded queues, the decoding
//! replay uses, and the reader of logs cut short (`tgmp-runtime recover`).

pub mod channels;
pub mod foxglove;
pub mod json;
pub mod recover;
pub mod writer;

pub use recover::{Extent, LogReader};
pub use writer::{LogError, LogSummary, Logger};
