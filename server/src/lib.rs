//! seamap's mapping service: the method of `seamap-core` run as sessions that vehicles
//! stream into and planners query, over gRPC, HTTP and Zenoh.
//!
//! Data flows one way: a transport in [`api`] validates what it receives through
//! `seamap-proto`'s conversions and hands it to a session in [`session`]; a session's
//! vehicle workers run the core's `VehiclePipeline`, its map writer folds each keyframe
//! into the map, and queries, exports and deltas are answered at one map version. Sessions
//! know no transport; transports reach maps only through a session, once [`auth`] has
//! allowed the caller.
//!
//! What it may depend on: every other seamap crate (core, sim for `--demo`, proto,
//! segmentation, and the client's sender for `--demo`'s vehicle) and the service's stack
//! (tokio, tonic, axum, zenoh). Nothing depends on it but the end-to-end tests.
//!
//! A service with one session, fed and queried in-process:
//!
//! ```
//! use seamap_core::geometry::Point;
//! use seamap_core::session_data::SessionSpec;
//! use seamap_server::session::{ServiceSettings, SessionRegistry};
//!
//! # tokio::runtime::Runtime::new().unwrap().block_on(async {
//! let registry = SessionRegistry::new(ServiceSettings::default());
//! let session = registry.create(Some("harbour"), SessionSpec::default()).unwrap();
//! let answer = session.occupancy_at(vec![Point::new(1.0, 0.0, 0.0)]).await.unwrap();
//! assert_eq!(answer.value.len(), 1);
//! # });
//! ```

pub mod api;
pub mod auth;
mod duration_serde;
pub mod session;
pub mod storage;
