//! Sessions: everything between a validated input and the map.
//!
//! Per vehicle, time handling before fusion: approximate-time synchronisation of the two
//! pings and the camera frame ([`Synchroniser`]), pose interpolation at ping time
//! ([`PoseTrack`]), the [`KeyframeGate`], glued to a fuser by [`VehiclePipeline`].
//!
//! Per session ([`MappingSession`], kept by the [`SessionRegistry`]): the shared map, one
//! worker per vehicle behind a bounded queue (fusion runs on a pool shared by all
//! sessions), one map writer, and the [`DeltaLog`] that watchers follow. Sessions know no
//! transport: the `api` adapters call them.

mod delta_log;
mod keyframe_gate;
mod map_queries;
mod map_writer;
mod mapping_session;
mod metrics;
mod pose_track;
mod refusal;
mod registry;
mod session_error;
mod spec;
mod synchroniser;
mod vehicle_pipeline;
mod vehicle_worker;

pub use delta_log::{DeltaLog, MapDelta};
pub use keyframe_gate::KeyframeGate;
pub use map_queries::Versioned;
pub use mapping_session::{DeltaWatch, MappingSession, ServiceSettings, SessionSummary, VehicleSummary};
pub use metrics::{HistogramSnapshot, ITEM_KINDS, LATENCY_BUCKETS, ServiceMetrics};
pub use pose_track::{PoseError, PoseTrack};
pub use refusal::{Refusal, RefusalReason};
pub use registry::SessionRegistry;
pub use session_error::SessionError;
pub use spec::{ConfidenceOverrides, MapOverrides, Segmentation, SessionSpec};
pub use synchroniser::{Companion, Stream, StreamError, SyncedSet, Synchroniser};
pub use vehicle_pipeline::{
    IngestError, MAX_POSE_DISTANCE, POSE_RETENTION, PipelineStats, SYNC_SLOP, VehiclePipeline,
};
pub use vehicle_worker::{ItemOutcome, ItemTicket};
