//! Sessions as a service: the registry, and per session a [`MappingSession`], a thin
//! façade over parts with one job each:
//!
//! - `vehicle_table.rs`: the vehicles, each with a bounded queue into its worker
//!   (`vehicle_worker.rs`, which runs the core's `VehiclePipeline` on a fusion pool all
//!   sessions share; frames the session's model segments keep their place,
//!   `frames_at_model.rs`) and what the session holds of its streams;
//! - `admission.rs`: every check an item passes before it is accepted, and the counting
//!   of its refusal (transports hand items in through `api::admission`);
//! - `map_handle.rs`: the map with its one writer (`map_writer.rs`), its delta log
//!   (`delta_log.rs`) and its watchers (`delta_watch.rs`); `map_queries.rs` answers at
//!   one map version;
//! - `durability.rs`: a durable session's log appends, manifest and snapshots;
//!   `recovery.rs` brings one back (the files are `storage::SessionFiles`).
//!
//! What a session is configured with and reports is the core's `session` model; what
//! the service's sessions share is `service.rs`. Sessions know no transport and no wire
//! type: the `api` adapters call them.

mod admission;
mod corrections_in_flight;
mod delta_log;
mod delta_watch;
mod durability;
mod frames_at_model;
mod latest_pings;
mod limits;
mod map_handle;
mod map_queries;
mod map_writer;
mod mapping_session;
mod metrics;
mod recovery;
mod registry;
mod service;
mod session_error;
mod vehicle_path;
mod vehicle_table;
mod vehicle_worker;

pub use admission::{FrameSizes, ItemOrigin, MAX_STREAMS_PER_VEHICLE, Submitted};
pub use delta_log::DeltaLog;
pub use delta_watch::DeltaWatch;
pub use latest_pings::LatestPings;
pub use limits::{Limit, LimitCounters, LimitReached, ResourceLimits};
pub use map_queries::{OctomapTree, PointsClearance, PublishedMap, Versioned};
pub use map_writer::CorrectionReport;
pub use mapping_session::MappingSession;
pub use metrics::{
    HistogramSnapshot, ITEM_KINDS, LATENCY_BUCKETS, MapGaugeValues, MapGauges, ServiceMetrics,
};
pub use recovery::Recovery;
pub use registry::{RecoveryReport, SessionRegistry};
pub use service::{CorrectionSettings, IngestSettings, PlannerSettings, ServiceSettings};
pub use session_error::{ErrorKind, SessionError};
pub use vehicle_path::VehiclePath;
pub use vehicle_worker::{ItemOutcome, ItemTicket};
