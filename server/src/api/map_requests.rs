//! The Map service's requests answered from a session, whichever transport asked: gRPC
//! and Zenoh both call these, so their answers cannot differ.

use nalgebra::Vector3;
use seamap_proto::v1;

use crate::session::{MappingSession, SessionError};
use seamap_core::error::FieldError;
use seamap_proto::convert::{
    clearance_to_wire, export_format_from_wire, grid_request_from_wire, map_edit_from_wire,
    map_stats_to_wire, nav_correction_from_wire, obstacles_from_wire, occupancy_grid_to_wire,
    path_check_to_wire, point_from_wire, points_from_columns, ray_to_wire, state_filter_from_wire,
    voxel_columns,
};

/// Occupancy at the request's points.
pub async fn occupancy(
    session: &MappingSession,
    request: &v1::OccupancyRequest,
) -> Result<v1::OccupancyResponse, FieldError> {
    let points = points_from_columns("xyz_m", &request.xyz_m)?;
    let answer = session.occupancy_at(points.clone()).await?;
    Ok(v1::OccupancyResponse {
        map_version: answer.version,
        voxels: Some(voxel_columns(points.iter().zip(&answer.value))),
    })
}

/// The voxels in the request's box.
pub async fn voxels_in_box(
    session: &MappingSession,
    request: &v1::BoxRequest,
) -> Result<v1::BoxResponse, FieldError> {
    let filter = state_filter_from_wire(request.occupied, request.free, request.unknown);
    let (min, max) = (
        point_from_wire(request.min.as_ref()),
        point_from_wire(request.max.as_ref()),
    );
    let answer = session.voxels_in_box(min, max, filter).await?;
    Ok(v1::BoxResponse {
        map_version: answer.version,
        voxels: Some(voxel_columns(
            answer.value.iter().map(|v| (&v.centre, &v.estimate)),
        )),
    })
}

/// Applies the request's map edit.
pub async fn edit(
    session: &MappingSession,
    request: &v1::EditMapRequest,
) -> Result<v1::EditMapResponse, SessionError> {
    let report = session
        .edit_map(map_edit_from_wire(request.edit.as_ref())?)
        .await?;
    Ok(v1::EditMapResponse {
        map_version: report.version,
        forgotten: report.changed.len() as u64,
    })
}

/// Applies the request's navigation correction.
pub async fn correct_navigation(
    session: &MappingSession,
    request: &v1::CorrectNavigationRequest,
) -> Result<v1::CorrectNavigationResponse, SessionError> {
    let (vehicle_id, correction) = nav_correction_from_wire(request.correction.as_ref())?;
    let report = session.correct_navigation(&vehicle_id, correction).await?;
    Ok(v1::CorrectNavigationResponse {
        moved: report.moved as u64,
        map_version: report.map_version,
    })
}

/// The first occupied voxel along the request's ray.
pub async fn ray(session: &MappingSession, request: &v1::RayRequest) -> Result<v1::RayResponse, FieldError> {
    let origin = point_from_wire(request.origin.as_ref());
    let direction: Vector3<f64> = point_from_wire(request.direction.as_ref()).coords;
    let answer = session
        .first_occupied_along_ray(origin, direction, request.max_range_m)
        .await?;
    Ok(ray_to_wire(&answer.value, answer.version))
}

/// The map's statistics.
pub async fn statistics(session: &MappingSession) -> v1::MapStatistics {
    let (stats, resolution) = session.statistics().await;
    map_stats_to_wire(&stats, resolution)
}

/// The map as a file of the requested format: its version and bytes.
pub async fn export(session: &MappingSession, format: i32) -> Result<(u64, Vec<u8>), FieldError> {
    let file = session.export(export_format_from_wire(format)?).await;
    Ok((file.version, file.value))
}

/// Each point's clearance.
pub async fn clearance(
    session: &MappingSession,
    request: &v1::ClearanceRequest,
) -> Result<v1::ClearanceResponse, FieldError> {
    let points = points_from_columns("xyz_m", &request.xyz_m)?;
    let answer = session
        .clearance(points, obstacles_from_wire(request.obstacles)?)
        .await?;
    Ok(clearance_to_wire(
        &answer.value.points,
        answer.value.max_distance,
        answer.version,
    ))
}

/// A path's tube checked.
pub async fn check_path(
    session: &MappingSession,
    request: &v1::PathCheckRequest,
) -> Result<v1::PathCheckResponse, FieldError> {
    let waypoints = points_from_columns("waypoints_xyz_m", &request.waypoints_xyz_m)?;
    let answer = session
        .check_path(
            waypoints,
            request.radius_m,
            obstacles_from_wire(request.obstacles)?,
        )
        .await?;
    Ok(path_check_to_wire(&answer.value, answer.version))
}

/// A depth band's 2-D occupancy grid.
pub async fn occupancy_grid(
    session: &MappingSession,
    request: &v1::OccupancyGridRequest,
) -> Result<v1::OccupancyGrid, FieldError> {
    let answer = session.occupancy_grid(grid_request_from_wire(request)?).await?;
    Ok(occupancy_grid_to_wire(&answer.value, answer.version))
}
