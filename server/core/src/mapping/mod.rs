//! Occupancy mapping: fused scans in, occupancy with uncertainty out.
//!
//! Three backends behind one trait, [`OccupancyMap`]: [`GpcMap`] (block-local Gaussian
//! processes with per-point noise fused by a nested BCM — the paper's GPC; with
//! [`GpParams::plain_gp`] the GP baseline) and [`LogOddsMap`] (OctoMap's log-odds sensor
//! model). A [`Scan`] is points in the map frame with their noise and the sensor origin.
//! Queries ([`occupancy_at`], [`voxels_in_box`], [`first_occupied_along_ray`],
//! [`map_stats`]) work on any backend. Every insert bumps the map's version and reports
//! the voxels it changed. Mapping does no I/O; `formats` writes maps out.
//!
//! ```
//! use seamap_core::geometry::Point;
//! use seamap_core::mapping::{GpParams, GpcMap, OccupancyMap, Scan, ScanPoint, VoxelState, occupancy_at};
//!
//! let mut map = GpcMap::new(GpParams::tank()).unwrap();
//! let wall: Vec<ScanPoint> = (0..40)
//!     .flat_map(|i| (0..40).map(move |j| ScanPoint {
//!         position: Point::new(1.0, -0.5 + 0.025 * f64::from(i), -0.5 + 0.025 * f64::from(j)),
//!         noise_var: 0.05,
//!     }))
//!     .collect();
//! for _ in 0..5 {
//!     map.insert(&Scan { origin: Point::origin(), points: wall.clone() }).unwrap();
//! }
//! let [wall_voxel, water] = occupancy_at(&map, &[Point::new(1.0125, 0.0125, 0.0125), Point::new(0.5, 0.0, 0.0)])
//!     .unwrap()
//!     .try_into()
//!     .unwrap();
//! assert_eq!(wall_voxel.state, VoxelState::Occupied);
//! assert_eq!(water.state, VoxelState::Free);
//! ```

mod bcm;
mod chunk_grid;
mod clearance;
mod clearance_slice;
mod distance_field;
mod gpc_map;
pub mod keys;
mod local_gp;
mod logodds_map;
mod map_delta;
mod map_edit;
mod occupancy_grid;
mod params;
mod path_check;
mod query;
mod raycast;
mod scan_terms;
mod state_counts;
#[cfg(test)]
mod test_maps;
mod training;
mod voxel_set;

use std::fmt;

pub use bcm::BcmCell;
pub use clearance::{Clearance, FieldEntries, Obstacles, PointClearance};
pub use clearance_slice::{ClearanceSlice, clearance_slice};
pub use distance_field::{DistanceField, MAX_REACH_VOXELS, Nearest};
pub use gpc_map::GpcMap;
pub use keys::{VoxelGrid, VoxelKey};
pub use logodds_map::{LogOddsCounts, LogOddsMap};
pub use map_delta::{ClearanceDelta, MapDelta};
pub use map_edit::MapEdit;
pub use occupancy_grid::{CellClass, GridRequest, MAX_CELLS, OccupancyGrid, occupancy_grid};
pub use params::{GpParams, LogOddsParams, PriorRule};
pub use path_check::{Blocked, LeastClearance, MAX_TUBE_VOXELS, PathCheck, check_path};
pub use query::{
    BoxQuery, MapStats, OccupiedVoxels, RayHit, RayQuery, StateFilter, first_occupied_along_ray, map_stats,
    occupancy_at, voxels_in_box, voxels_sorted,
};
pub use scan_terms::{ScanTerms, TermChange, TermSign};
pub use state_counts::StateCounts;

use crate::error::FieldError;
use crate::geometry::Point;

/// A point to map, map frame, with its GP noise variance σ²_n (1/α of its source).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanPoint {
    /// Position, map frame, metres.
    pub position: Point,
    /// Noise variance, > 0.
    pub noise_var: f64,
}

/// One keyframe's points and the sensor origin their rays start from.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Sensor origin, map frame, metres.
    pub origin: Point,
    /// The points.
    pub points: Vec<ScanPoint>,
}

impl Scan {
    /// Refuses a scan with a non-finite origin, point or noise, a noise ≤ 0, or an origin
    /// or point outside the grid's key range (±`keys::MAX_KEY` voxels).
    pub fn validate_for(&self, grid: &VoxelGrid) -> Result<(), FieldError> {
        self.validate()?;
        let outside = |field: String, p: &Point| {
            FieldError::new(
                "scan",
                field,
                format_args!("{p} lies outside the map's key range (±{} voxels)", keys::MAX_KEY),
            )
        };
        grid.pos_to_key(&self.origin)
            .ok_or_else(|| outside("origin".into(), &self.origin))?;
        for (i, p) in self.points.iter().enumerate() {
            grid.pos_to_key(&p.position)
                .ok_or_else(|| outside(format!("points[{i}].position"), &p.position))?;
        }
        Ok(())
    }

    /// Refuses a scan with a non-finite origin, point or noise, or a noise ≤ 0.
    pub fn validate(&self) -> Result<(), FieldError> {
        const WHAT: &str = "scan";
        if !self.origin.coords.iter().all(|v| v.is_finite()) {
            return Err(FieldError::new(
                WHAT,
                "origin",
                format_args!("must be finite, got {}", self.origin),
            ));
        }
        for (i, p) in self.points.iter().enumerate() {
            if !p.position.coords.iter().all(|v| v.is_finite()) {
                return Err(FieldError::new(
                    WHAT,
                    format!("points[{i}].position"),
                    format_args!("must be finite, got {}", p.position),
                ));
            }
            if !(p.noise_var.is_finite() && p.noise_var > 0.0) {
                return Err(FieldError::new(
                    WHAT,
                    format!("points[{i}].noise_var"),
                    format_args!("must be finite and > 0, got {}", p.noise_var),
                ));
            }
        }
        Ok(())
    }
}

/// What a voxel is, for a planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VoxelState {
    /// Confidently empty.
    Free,
    /// Confidently occupied.
    Occupied,
    /// Never seen, or not seen well enough.
    Unknown,
}

/// A voxel's occupancy estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoxelEstimate {
    /// Occupancy probability.
    pub probability: f64,
    /// Posterior variance 1/Λ (GP maps); `None` where the backend has none (log-odds).
    pub variance: Option<f64>,
    /// The classification.
    pub state: VoxelState,
    /// Whether the voxel has data; `false` for the prior of a voxel never observed. An
    /// observed voxel in [`VoxelState::Unknown`] is *uncertain*, as [`MapStats`] counts it.
    pub observed: bool,
}

/// What one insert did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InsertReport {
    /// The map's version after the insert.
    pub version: u64,
    /// Every voxel whose estimate changed, each once, in a deterministic order (not
    /// sorted by key).
    pub changed: Vec<VoxelKey>,
    /// Training points (GP) or rays (log-odds) used.
    pub samples: usize,
}

/// The three mapping methods of the paper's comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// Heteroscedastic GP (each point's own noise): the paper's method.
    Gpc,
    /// GP with one noise, σ²_n = 0.01, for every point.
    Gp,
    /// Log-odds occupancy with ray casting (OctoMap's model).
    LogOdds,
}

/// A map's raw state, for snapshots: every known cell, sorted by key.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSnapshot {
    /// A GP map: parameters and its cells' sums.
    Gp {
        /// Its parameters.
        params: GpParams,
        /// Version at the snapshot.
        version: u64,
        /// Cells.
        cells: Vec<(VoxelKey, BcmCell)>,
    },
    /// A log-odds map: parameters and each cell's hits and misses.
    LogOdds {
        /// Its parameters.
        params: LogOddsParams,
        /// Version at the snapshot.
        version: u64,
        /// Cells.
        cells: Vec<(VoxelKey, LogOddsCounts)>,
    },
}

impl MapSnapshot {
    /// Rebuilds the map the snapshot was taken of.
    pub fn restore(&self) -> Result<Box<dyn OccupancyMap>, FieldError> {
        Ok(match self {
            MapSnapshot::Gp {
                params,
                version,
                cells,
            } => Box::new(GpcMap::restore(*params, *version, cells)?),
            MapSnapshot::LogOdds {
                params,
                version,
                cells,
            } => Box::new(LogOddsMap::restore(*params, *version, cells)?),
        })
    }
}

/// An occupancy map of any backend. Maps are `Send + Sync`: queries take `&self`.
pub trait OccupancyMap: Send + Sync + fmt::Debug {
    /// Which method the map runs.
    fn backend(&self) -> Backend;
    /// Its voxel grid.
    fn grid(&self) -> VoxelGrid;
    /// What `scan` adds to this map, voxel by voxel: computed from the scan and the map's
    /// parameters alone (not its cells), so it may run while others read the map. A
    /// refused scan (non-finite, outside the key range) is refused here.
    fn terms(&self, scan: &Scan) -> Result<ScanTerms, FieldError>;
    /// Adds or takes out scans' terms (each made by [`Self::terms`] of this map), one
    /// version step for all. Taking out the terms a scan was folded in with leaves the
    /// map's cells exactly as if it never had been: every voxel only it touched is
    /// unobserved again. `changed` lists every voxel whose estimate may have changed.
    fn apply(&mut self, changes: &[TermChange<'_>]) -> InsertReport;
    /// Forgets what the map holds of these voxels: each is as if never observed (the
    /// prior) until a later scan maps it again. One version step, whatever it removed;
    /// `changed` lists the voxels that had data.
    fn forget(&mut self, keys: &[VoxelKey]) -> InsertReport;
    /// The estimate of a voxel the map has data for; `None` if never observed.
    fn lookup(&self, key: VoxelKey) -> Option<VoxelEstimate>;
    /// The estimate of a voxel never observed (the prior).
    fn prior(&self) -> VoxelEstimate;
    /// Every voxel with data, in hash order.
    fn known_voxels_unsorted(&self) -> Box<dyn Iterator<Item = (VoxelKey, VoxelEstimate)> + '_>;
    /// Number of voxels with data.
    fn known_count(&self) -> usize;
    /// Voxels with data by state, kept up to date by every insert (no walk of the map).
    fn state_counts(&self) -> StateCounts;
    /// Bytes of voxel storage.
    fn memory_bytes(&self) -> usize;
    /// Inserts so far (restored maps keep their version).
    fn version(&self) -> u64;
    /// The raw state, for snapshots.
    fn snapshot(&self) -> MapSnapshot;

    /// Folds one scan into the map; a refused scan leaves the map unchanged.
    fn insert(&mut self, scan: &Scan) -> Result<InsertReport, FieldError> {
        let terms = self.terms(scan)?;
        Ok(self.apply(&[TermChange::add(&terms)]))
    }

    /// The estimate of any voxel: its data, or the prior.
    fn estimate(&self, key: VoxelKey) -> VoxelEstimate {
        self.lookup(key).unwrap_or_else(|| self.prior())
    }
}

/// A new empty map of a backend with a parameter preset ("tank" or "marina").
pub fn new_map(backend: Backend, preset: &str) -> Result<Box<dyn OccupancyMap>, FieldError> {
    new_map_with(backend, GpParams::preset(preset)?)
}

/// A new empty map of a backend; the log-odds map takes the resolution and range of `gp`.
pub fn new_map_with(backend: Backend, gp: GpParams) -> Result<Box<dyn OccupancyMap>, FieldError> {
    Ok(match backend {
        Backend::Gpc => Box::new(GpcMap::new(gp)?),
        Backend::Gp => Box::new(GpcMap::new(gp.plain_gp())?),
        Backend::LogOdds => Box::new(LogOddsMap::new(LogOddsParams {
            resolution: gp.resolution,
            max_range: gp.max_range,
            ..LogOddsParams::default()
        })?),
    })
}
