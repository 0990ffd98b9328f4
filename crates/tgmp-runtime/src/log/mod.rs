//! MCAP logs of the runtime (docs/specification.md section 7): JSON channels with JSON Schemas, written by
//! a thread behind bounded queues, the decoders replay uses, and the reader of logs cut short
//! (`tgmp-runtime recover`).

pub mod channels;
pub mod json;
pub mod recover;
pub mod writer;

pub use recover::{Extent, LogReader};
pub use writer::{LogError, LogSummary, Logger};
