//! Transports: gRPC ([`grpc`]), HTTP ([`http`]) and Zenoh ([`zenoh`](mod@zenoh)). Each turns its requests into
//! calls on the [`SessionRegistry`](crate::session::SessionRegistry) and its sessions,
//! converting through [`seamap_proto::convert`]; none of them touches a map directly.

pub mod grpc;
pub mod http;
mod ingest_stream;
pub mod map_requests;
pub mod zenoh;

pub use ingest_stream::{IngestStream, Progress, Rejected, WINDOW};
