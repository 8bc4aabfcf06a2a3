//! Query answers, statistics and deltas on the wire.

use seamap_proto::v1;

use crate::geometry::Point;
use crate::mapping::{MapStats, RayQuery, VoxelEstimate, VoxelState};
use crate::session::MapDelta;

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
