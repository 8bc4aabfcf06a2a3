//! What sessions keep on disk. So far the building blocks: the data directory, held by one
//! server at a time (`data_dir.rs`), files replaced whole or not at all (`atomic_file.rs`,
//! for manifests and snapshots), and the write-ahead log's framed, checksummed records
//! (`record.rs`) in segment files of bounded size (`segment_log.rs`), with torn and
//! corrupt tails detected and cut when a log is opened, written by one thread that lets
//! one `fsync` cover every record of a commit window (`group_commit.rs`). Sessions do not
//! use them yet (durable sessions are being built on them).

pub mod atomic_file;
pub mod checked_file;
pub mod data_dir;
pub mod group_commit;
pub mod record;
pub mod segment_log;

pub use data_dir::{DataDir, DataDirError};
pub use group_commit::{Durable, FsyncPolicy, GroupCommit, wait_durable};
pub use segment_log::{CutTail, LogError, SegmentLog, SyncPoint, read_from};
