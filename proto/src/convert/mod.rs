//! The wire schema (`seamap.v1`, crate `seamap-proto`) meets the domain types here and
//! nowhere else: each conversion from the wire validates, and fails with a
//! [`FieldError`](seamap_core::error::FieldError) naming the message and field that was wrong.

mod camera;
mod logged_item;
mod map_answers;
mod map_edit;
mod nav_correction;
mod pipeline_state;
mod point_cloud;
mod pose;
mod refusal;
mod sensor_message;
mod session;
mod sonar_ping;

pub use camera::{label_image_from_wire, label_image_to_wire, rgb_image_from_wire, rgb_image_to_wire};
pub use logged_item::logged_item_bytes;
pub use map_answers::{
    clearance_to_wire, delta_to_wire, export_format_from_wire, export_format_to_wire, grid_request_from_wire,
    map_stats_to_wire, obstacles_from_wire, obstacles_to_wire, occupancy_grid_from_wire,
    occupancy_grid_to_wire, path_check_to_wire, point_from_wire, point_to_wire, points_from_columns,
    ray_to_wire, state_filter_from_wire, voxel_columns, voxel_state_to_wire,
};
pub use map_edit::{map_edit_from_wire, map_edit_to_wire};
pub use nav_correction::{nav_correction_from_wire, nav_correction_to_wire};
pub use pipeline_state::{pipeline_state_from_wire, pipeline_state_to_wire};
pub use point_cloud::{point_cloud_from_wire, point_cloud_to_wire};
pub use pose::{pose_from_wire, pose_to_wire, transform_from_wire, transform_to_wire};
pub use refusal::refusal_reason_to_wire;
pub use sensor_message::{sensor_data_from_wire, sensor_data_to_wire, sensor_message};
pub use session::{
    held_stamps_from_wire, held_stamps_to_wire, method_from_wire, method_to_wire, session_spec_from_wire,
    session_spec_to_wire, session_to_wire, stream_positions_to_wire, vehicle_to_wire,
};
pub use sonar_ping::{sonar_ping_from_wire, sonar_ping_to_wire};

use seamap_core::error::FieldError;

/// The little-endian bytes the schema's `*_u16_le` fields carry.
fn u16s_to_le(values: &[u16]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// The values of a `*_u16_le` field; an odd byte count is an error naming `what`'s
/// `field` and what its values are (`samples`, `labels`).
fn u16s_from_le(what: &'static str, field: &str, values: &str, bytes: &[u8]) -> Result<Vec<u16>, FieldError> {
    if !bytes.len().is_multiple_of(2) {
        return Err(FieldError::new(
            what,
            field,
            format_args!("has {} bytes, not a whole number of u16 {values}", bytes.len()),
        ));
    }
    Ok(bytes
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect())
}
