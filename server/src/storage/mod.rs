//! What sessions keep on disk. So far the write-ahead log's building blocks: framed,
//! checksummed records (`record.rs`) in segment files of bounded size (`segment_log.rs`),
//! with torn and corrupt tails detected and cut when a log is opened. Sessions do not use
//! it yet (durable sessions are being built on it).

pub mod record;
pub mod segment_log;

pub use segment_log::{CutTail, LogError, SegmentLog, read_from};
