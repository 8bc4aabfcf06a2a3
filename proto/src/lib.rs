//! seamap's wire schema, `seamap.v1`, the Rust code generated from it, and every
//! conversion between it and the core's domain types.
//!
//! The `.proto` files live beside this crate in `seamap/v1/`, compiled by `protox` (no
//! `protoc`). Messages are plain prost structs; services come with tonic clients and
//! servers. [`convert`] is the one place where wire types meet the core (each conversion
//! from the wire validates and names the field that was wrong), so fusion and mapping
//! never see a generated type; [`recording`] is the `SMREC001` file of one vehicle's
//! streams in this schema.
//!
//! What it may depend on: `seamap-core`, prost and tonic (for the generated services).
//!
//! ```
//! use prost::Message;
//! use seamap_proto::v1::{Pose, SensorMessage, sensor_message::Payload};
//!
//! let msg = SensorMessage {
//!     vehicle_id: "rov1".into(),
//!     payload: Some(Payload::Pose(Pose { stamp_s: 1.0, qw: 1.0, ..Default::default() })),
//! };
//! let back = SensorMessage::decode(msg.encode_to_vec().as_slice()).unwrap();
//! assert_eq!(back, msg);
//! ```

pub mod convert;
pub mod recording;

/// `seamap.v1`: sensor messages and the ingest service.
#[allow(missing_debug_implementations, clippy::all)]
pub mod v1 {
    tonic::include_proto!("seamap.v1");
}

/// HTTP/2 flow-control window per gRPC stream that server and clients use, bytes: a
/// 256 kB ping or a 10,000-point answer goes in one round trip rather than waiting for
/// window updates.
pub const STREAM_WINDOW: u32 = 4 << 20;

/// Encoded file-descriptor set of every `seamap.v1` file, for gRPC server reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/seamap_descriptor.bin"));
