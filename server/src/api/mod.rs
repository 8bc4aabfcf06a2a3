//! Transports: gRPC ([`grpc`]), HTTP ([`http`]), Zenoh ([`zenoh`](mod@zenoh)), ROS 2
//! over rmw_zenoh ([`ros2`], on the Zenoh session) and Foxglove's WebSocket protocol
//! ([`foxglove`]). Each turns its requests into
//! calls on the [`SessionRegistry`](crate::session::SessionRegistry) and its sessions,
//! converting through [`seamap_proto::convert`]; none of them touches a map directly.
//! No transport imports another: what several share lives beside them —
//! [`connection_limits`], [`tls`], `serve` (hyper serving of an axum router, and the
//! caller a request names: the HTTP and Foxglove servers), [`map_requests`],
//! [`watch_backlog`].

mod admission;
pub mod connection_limits;
pub mod foxglove;
pub mod grpc;
pub mod http;
mod ingest_stream;
pub mod map_requests;
mod registration;
pub mod ros2;
mod serve;
pub mod tls;
pub mod watch_backlog;
pub mod zenoh;

pub use ingest_stream::{IngestStream, Progress, Rejected, WINDOW};
