//! A map's change at one version: the voxels an insert changed, or the whole map.

use crate::geometry::Point;
use crate::mapping::{OccupancyMap, StateFilter, VoxelEstimate, voxels_sorted};

/// Voxels whose estimate changed at a map version, or (with `reset`) the whole map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapDelta {
    /// The map's version after the change.
    pub version: u64,
    /// The voxels are every voxel with data: replace any replica.
    pub reset: bool,
    /// Voxel edge, metres.
    pub resolution: f64,
    /// Each changed voxel's centre and new estimate.
    pub voxels: Vec<(Point, VoxelEstimate)>,
}

impl MapDelta {
    /// The whole map as a reset.
    pub fn whole_map(map: &dyn OccupancyMap) -> Self {
        let grid = map.grid();
        Self {
            version: map.version(),
            reset: true,
            resolution: grid.resolution(),
            voxels: voxels_sorted(map, StateFilter::ALL)
                .into_iter()
                .map(|(k, e)| (grid.key_to_pos(k), e))
                .collect(),
        }
    }
}
