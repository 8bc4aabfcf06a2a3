//! Query answers, statistics and deltas on the wire.

use crate::v1;

use seamap_core::error::FieldError;
use seamap_core::formats::MapFormat;
use seamap_core::geometry::Point;
use seamap_core::mapping::MapDelta;
use seamap_core::mapping::{MapStats, RayQuery, StateFilter, VoxelEstimate, VoxelState};

/// A point as a wire message.
pub fn point_to_wire(p: &Point) -> v1::Point {
    v1::Point {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// A point from a wire message; unset is the origin (queries check finiteness).
pub fn point_from_wire(msg: Option<&v1::Point>) -> Point {
    msg.map_or(Point::origin(), |p| Point::new(p.x, p.y, p.z))
}

/// Points from a flat `x0, y0, z0, x1, …` column; its length must be a multiple of 3.
pub fn points_from_columns(field: &str, xyz: &[f64]) -> Result<Vec<Point>, FieldError> {
    if !xyz.len().is_multiple_of(3) {
        return Err(FieldError::new(
            "query",
            field,
            format_args!("has {} values, not three per point", xyz.len()),
        ));
    }
    Ok(xyz
        .chunks_exact(3)
        .map(|c| Point::new(c[0], c[1], c[2]))
        .collect())
}

/// The states a box query asks for; none asked means occupied only.
pub fn state_filter_from_wire(occupied: bool, free: bool, unknown: bool) -> StateFilter {
    if occupied || free || unknown {
        StateFilter {
            occupied,
            free,
            unknown,
        }
    } else {
        StateFilter::OCCUPIED
    }
}

/// The wire's name of a file format.
pub fn export_format_to_wire(format: MapFormat) -> v1::ExportFormat {
    match format {
        MapFormat::Ply => v1::ExportFormat::Ply,
        MapFormat::OctomapBt => v1::ExportFormat::Bt,
        MapFormat::Pcd => v1::ExportFormat::Pcd,
        MapFormat::Snapshot => v1::ExportFormat::Snapshot,
        MapFormat::FoxgloveMcap => v1::ExportFormat::Mcap,
    }
}

/// The file format of an export request; unspecified is an error.
pub fn export_format_from_wire(value: i32) -> Result<MapFormat, FieldError> {
    match v1::ExportFormat::try_from(value) {
        Ok(v1::ExportFormat::Ply) => Ok(MapFormat::Ply),
        Ok(v1::ExportFormat::Bt) => Ok(MapFormat::OctomapBt),
        Ok(v1::ExportFormat::Pcd) => Ok(MapFormat::Pcd),
        Ok(v1::ExportFormat::Snapshot) => Ok(MapFormat::Snapshot),
        Ok(v1::ExportFormat::Mcap) => Ok(MapFormat::FoxgloveMcap),
        _ => Err(FieldError::new(
            "export request",
            "format",
            format_args!("is {value}; expected EXPORT_FORMAT_PLY, _BT, _PCD or _SNAPSHOT"),
        )),
    }
}

/// The wire's voxel state.
pub fn voxel_state_to_wire(state: VoxelState) -> v1::VoxelState {
    match state {
        VoxelState::Unknown => v1::VoxelState::Unknown,
        VoxelState::Free => v1::VoxelState::Free,
        VoxelState::Occupied => v1::VoxelState::Occupied,
    }
}

/// Positions and estimates as columns (variance NaN where the backend has none).
pub fn voxel_columns<'a>(
    voxels: impl IntoIterator<Item = (&'a Point, &'a VoxelEstimate)>,
) -> v1::VoxelColumns {
    let mut c = v1::VoxelColumns::default();
    for (p, e) in voxels {
        c.xyz_m.extend([p.x, p.y, p.z]);
        c.probability.push(e.probability);
        c.variance.push(e.variance.unwrap_or(f64::NAN));
        c.state.push(voxel_state_to_wire(e.state) as i32);
        c.observed.push(e.observed);
    }
    c
}

/// Map statistics as a wire message.
pub fn map_stats_to_wire(s: &MapStats, resolution: f64) -> v1::MapStatistics {
    v1::MapStatistics {
        map_version: s.version,
        known: s.known as u64,
        occupied: s.occupied as u64,
        free: s.free as u64,
        uncertain: s.uncertain as u64,
        bounds_min: s.bounds.map(|(lo, _)| point_to_wire(&lo)),
        bounds_max: s.bounds.map(|(_, hi)| point_to_wire(&hi)),
        memory_bytes: s.memory_bytes as u64,
        resolution_m: resolution,
    }
}

/// A ray query's answer as a wire message.
pub fn ray_to_wire(q: &RayQuery, map_version: u64) -> v1::RayResponse {
    v1::RayResponse {
        map_version,
        hit: q.hit.is_some(),
        hit_centre: q.hit.as_ref().map(|h| point_to_wire(&h.centre)),
        hit_distance_m: q.hit.as_ref().map_or(0.0, |h| h.distance),
        hit_probability: q.hit.as_ref().map_or(0.0, |h| h.estimate.probability),
        unknown_before: q.unknown_before.len() as u32,
        crossed: q.crossed as u32,
    }
}

/// A delta as a wire message.
pub fn delta_to_wire(d: &MapDelta) -> v1::MapDelta {
    v1::MapDelta {
        map_version: d.version,
        reset: d.reset,
        resolution_m: d.resolution,
        voxels: Some(voxel_columns(d.voxels.iter().map(|(p, e)| (p, e)))),
    }
}
