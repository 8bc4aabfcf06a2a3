//! A vehicle's registration as every transport that takes one (gRPC, HTTP) hands it to
//! its session: the ROS 2 binding is checked here, where transports live, then the
//! session registers the vehicle.

use seamap_core::geometry::Transform;
use seamap_core::session_data::VehicleSummary;

use crate::session::{MappingSession, SessionError};

/// Registers a vehicle with its rig file's text, `T_map_odom` and its ROS 2 binding's
/// text (empty: none).
pub(crate) async fn register_vehicle(
    session: &MappingSession,
    vehicle_id: &str,
    rig_toml: &str,
    alignment: Transform,
    ros2_binding_toml: &str,
) -> Result<VehicleSummary, SessionError> {
    crate::api::ros2::check_binding(ros2_binding_toml, session.spec().method)?;
    session
        .register_vehicle(vehicle_id, rig_toml, alignment, ros2_binding_toml)
        .await
}
