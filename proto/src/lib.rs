//! seamap's wire schema, `seamap.v1`, and the Rust code generated from it.
//!
//! The `.proto` files live beside this crate in `seamap/v1/`. Messages are plain prost
//! structs; services come with tonic clients and servers. Conversions between these types
//! and the server's domain types are the only place where wire types meet the core, so the
//! fusion and mapping code never sees a generated type.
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

/// `seamap.v1`: sensor messages and the ingest service.
#[allow(missing_debug_implementations, clippy::all)]
pub mod v1 {
    tonic::include_proto!("seamap.v1");
}

/// Encoded file-descriptor set of every `seamap.v1` file, for gRPC server reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/seamap_descriptor.bin"));
