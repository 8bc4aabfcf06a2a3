//! Sessions as a service: the registry, and per session the shared map, one worker per
//! vehicle behind a bounded queue (fusion runs on a pool shared by all sessions), one map
//! writer, and the [`DeltaLog`] that watchers follow.
//!
//! Each vehicle worker runs the core's `VehiclePipeline` (synchronisation, poses,
//! keyframes, fusion); what a session is configured with and reports is the core's
//! `session` model. Sessions know no transport: the `api` adapters call them.

mod delta_log;
mod latest_pings;
mod limits;
mod map_queries;
mod map_writer;
mod mapping_session;
mod metrics;
mod persistence;
mod registry;
mod session_error;
mod session_store;
mod vehicle_path;
mod vehicle_worker;

pub use delta_log::DeltaLog;
pub use latest_pings::LatestPings;
pub use limits::{Limit, LimitCounters, LimitReached, ResourceLimits};
pub use map_queries::Versioned;
pub use mapping_session::{
    DeltaWatch, ItemOrigin, MAX_STREAMS_PER_VEHICLE, MappingSession, ServiceSettings, Submitted,
};
pub use metrics::{
    HistogramSnapshot, ITEM_KINDS, LATENCY_BUCKETS, MapGaugeValues, MapGauges, ServiceMetrics,
};
pub use persistence::Recovery;
pub use registry::SessionRegistry;
pub use session_error::SessionError;
pub use session_store::{StorageSettings, StoreError};
pub use vehicle_path::VehiclePath;
pub use vehicle_worker::{ItemOutcome, ItemTicket};
