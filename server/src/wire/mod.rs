//! The wire schema (`seamap.v1`, crate `seamap-proto`) meets the domain types here and
//! nowhere else: each conversion from the wire validates, and fails with a
//! [`FieldError`](crate::error::FieldError) naming the message and field that was wrong.

mod camera;
mod pose;
mod sonar_ping;

pub use camera::{label_image_from_wire, label_image_to_wire, rgb_image_from_wire, rgb_image_to_wire};
pub use pose::{pose_from_wire, pose_to_wire};
pub use sonar_ping::{sonar_ping_from_wire, sonar_ping_to_wire};
