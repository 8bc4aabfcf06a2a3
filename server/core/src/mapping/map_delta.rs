//! A map's change at one version: the voxels an insert changed, or the whole map.

use std::sync::Arc;

use crate::geometry::Point;
use crate::mapping::{
    Clearance, FieldEntries, Obstacles, OccupancyMap, StateFilter, VoxelEstimate, voxels_sorted,
};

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
    /// The clearance fields' changes at this version, while a watcher asks for them.
    pub clearance: Option<Arc<ClearanceDelta>>,
}

/// The clearance fields' part of a delta: the entries that changed, or (with `reset`)
/// every entry of a field, at the delta's version.
#[derive(Debug, Clone, PartialEq)]
pub struct ClearanceDelta {
    /// The entries are a whole field: replace any copy.
    pub reset: bool,
    /// The fields' maximum distance, metres.
    pub max_distance: f64,
    /// Entries of the field to occupied voxels (`None`: not carried).
    pub occupied: Option<FieldEntries>,
    /// Entries of the field to voxels not known free (`None`: not carried).
    pub occupied_or_unknown: Option<FieldEntries>,
}

impl ClearanceDelta {
    /// The entries of the field to `obstacles`, if carried.
    pub fn entries(&self, obstacles: Obstacles) -> Option<&FieldEntries> {
        match obstacles {
            Obstacles::Occupied => self.occupied.as_ref(),
            Obstacles::OccupiedOrUnknown => self.occupied_or_unknown.as_ref(),
        }
    }

    /// Every entry of the field to `obstacles`, as a reset.
    pub fn whole_field(clearance: &Clearance, obstacles: Obstacles) -> Self {
        let entries = Some(clearance.entries(obstacles));
        let (occupied, occupied_or_unknown) = match obstacles {
            Obstacles::Occupied => (entries, None),
            Obstacles::OccupiedOrUnknown => (None, entries),
        };
        Self {
            reset: true,
            max_distance: clearance.max_distance(),
            occupied,
            occupied_or_unknown,
        }
    }

    /// Entries carried, of both fields.
    pub fn len(&self) -> usize {
        self.occupied.as_ref().map_or(0, Vec::len) + self.occupied_or_unknown.as_ref().map_or(0, Vec::len)
    }

    /// Whether it carries no entry.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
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
            clearance: None,
        }
    }

    /// What it carries, voxels and clearance entries.
    pub fn size(&self) -> usize {
        self.voxels.len() + self.clearance.as_ref().map_or(0, |c| c.len())
    }
}
