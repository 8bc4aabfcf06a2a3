//! The log-odds occupancy map: OctoMap's sensor model with ray casting (the paper's
//! OctoMap baseline). Per scan, as OctoMap's `insertPointCloud`: every voxel a ray crosses
//! is updated once as a miss, every end voxel once as a hit (a hit wins over a miss), and
//! rays longer than the maximum range are cut there without a hit.
//!
//! Where we differ: OctoMap clamps a cell's log-odds at every update, which makes the map
//! depend on the order of its scans and a scan impossible to take out. Each cell here
//! counts its hits and misses and the log-odds is clamped when read, so the map is a sum
//! of per-scan terms like the GP maps and a keyframe can be re-integrated at a corrected
//! pose exactly. The two agree on every cell whose evidence never ran past a clamp and
//! back; a cell that did keeps its whole history here (docs/corrections.md).

use rustc_hash::FxHashSet;

use crate::error::FieldError;
use crate::mapping::chunk_grid::ChunkGrid;
use crate::mapping::raycast::keys_between;
use crate::mapping::scan_terms::Terms;
use crate::mapping::{
    Backend, InsertReport, LogOddsParams, MapSnapshot, OccupancyMap, Scan, ScanTerms, StateCounts,
    TermChange, TermSign, VoxelEstimate, VoxelGrid, VoxelKey, VoxelState,
};

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// A log-odds cell's raw state: how many scans hit it and how many crossed it. Its
/// log-odds is `hits·logit(prob_hit) + misses·logit(prob_miss)`, clamped when read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LogOddsCounts {
    /// Scans whose ray ended in the voxel.
    pub hits: u32,
    /// Scans whose ray crossed it.
    pub misses: u32,
}

/// A log-odds occupancy map.
#[derive(Debug, Clone)]
pub struct LogOddsMap {
    params: LogOddsParams,
    grid: VoxelGrid,
    cells: ChunkGrid<LogOddsCounts>,
    counts: StateCounts,
    version: u64,
    hit: f64,
    miss: f64,
    clamp: (f64, f64),
    occupied: f32,
}

impl LogOddsMap {
    /// An empty map; the parameters are validated.
    pub fn new(params: LogOddsParams) -> Result<Self, FieldError> {
        params.validate()?;
        Ok(Self {
            params,
            grid: VoxelGrid::new(params.resolution),
            cells: ChunkGrid::new(),
            counts: StateCounts::default(),
            version: 0,
            hit: logit(params.prob_hit),
            miss: logit(params.prob_miss),
            clamp: (logit(params.clamp_min), logit(params.clamp_max)),
            occupied: logit(params.occupied_thresh) as f32,
        })
    }

    pub(crate) fn restore(
        params: LogOddsParams,
        version: u64,
        cells: &[(VoxelKey, LogOddsCounts)],
    ) -> Result<Self, FieldError> {
        let mut map = Self::new(params)?;
        for (i, &(key, counts)) in cells.iter().enumerate() {
            if counts == LogOddsCounts::default() {
                return Err(FieldError::new(
                    "map snapshot",
                    format!("cells[{i}]"),
                    "a cell with neither hits nor misses",
                ));
            }
            map.cells.set(key, counts);
        }
        map.cells.end_change_set();
        for (_, &c) in map.cells.iter_unsorted() {
            map.counts.add(map.state_of(map.value(c)));
        }
        map.version = version;
        Ok(map)
    }

    /// The log-odds of a voxel, clamped (0 when never observed).
    pub fn log_odds(&self, key: VoxelKey) -> f32 {
        self.cells.get(key).map_or(0.0, |&c| self.value(c))
    }

    /// A cell's clamped log-odds.
    fn value(&self, c: LogOddsCounts) -> f32 {
        let (lo, hi) = self.clamp;
        (f64::from(c.hits) * self.hit + f64::from(c.misses) * self.miss).clamp(lo, hi) as f32
    }

    fn state_of(&self, l: f32) -> VoxelState {
        if l >= self.occupied {
            VoxelState::Occupied
        } else {
            VoxelState::Free
        }
    }

    fn estimate_of(&self, l: f32) -> VoxelEstimate {
        VoxelEstimate {
            probability: 1.0 - 1.0 / (1.0 + f64::from(l).exp()),
            variance: None,
            state: self.state_of(l),
            observed: true,
        }
    }
}

impl OccupancyMap for LogOddsMap {
    fn backend(&self) -> Backend {
        Backend::LogOdds
    }

    fn grid(&self) -> VoxelGrid {
        self.grid
    }

    fn terms(&self, scan: &Scan) -> Result<ScanTerms, FieldError> {
        scan.validate_for(&self.grid)?;
        let o = scan.origin;
        let mut free: FxHashSet<VoxelKey> = FxHashSet::default();
        let mut occupied: FxHashSet<VoxelKey> = FxHashSet::default();
        for p in &scan.points {
            let d = p.position - o;
            let length = d.norm();
            if length <= self.params.max_range {
                free.extend(keys_between(&self.grid, &o, &p.position));
                occupied.extend(self.grid.pos_to_key(&p.position));
            } else {
                free.extend(keys_between(
                    &self.grid,
                    &o,
                    &(o + d * (self.params.max_range / length)),
                ));
            }
        }
        let mut free: Vec<VoxelKey> = free.into_iter().filter(|k| !occupied.contains(k)).collect();
        let mut occupied: Vec<VoxelKey> = occupied.into_iter().collect();
        free.sort_unstable();
        occupied.sort_unstable();
        Ok(ScanTerms {
            terms: Terms::LogOdds { free, occupied },
            samples: scan.points.len(),
        })
    }

    fn apply(&mut self, changes: &[TermChange<'_>]) -> InsertReport {
        let mut samples = 0;
        for change in changes {
            let Terms::LogOdds { free, occupied } = &change.terms.terms else {
                panic!("GP terms applied to a log-odds map");
            };
            samples += change.terms.samples;
            for (keys, is_hit) in [(free, false), (occupied, true)] {
                for &key in keys {
                    if change.skips(&self.grid, key) {
                        continue;
                    }
                    let cell = self.cells.touch(key, LogOddsCounts::default());
                    let count = if is_hit { &mut cell.hits } else { &mut cell.misses };
                    match change.sign {
                        TermSign::Add => *count += 1,
                        TermSign::Remove => {
                            debug_assert!(*count > 0, "a term taken out was never added");
                            *count = count.saturating_sub(1);
                        }
                    }
                }
            }
        }
        let firsts = self.cells.end_change_set();
        let mut emptied = Vec::new();
        let mut changed = Vec::with_capacity(firsts.len());
        for (key, old) in firsts {
            let old = old.map(|c| self.value(c));
            if let Some(l) = old {
                self.counts.remove(self.state_of(l));
            }
            let cell = *self.cells.get(key).expect("written cells are known");
            let new = if cell == LogOddsCounts::default() {
                emptied.push(key);
                None
            } else {
                let l = self.value(cell);
                self.counts.add(self.state_of(l));
                Some(l)
            };
            // As OctoMap, a cell at its clamp that gets more of the same is no change.
            if new != old {
                changed.push(key);
            }
        }
        self.cells.remove(&emptied);
        self.version += 1;
        InsertReport {
            version: self.version,
            changed,
            samples,
        }
    }

    fn forget(&mut self, keys: &[VoxelKey]) -> InsertReport {
        let removed = self.cells.remove(keys);
        for &(_, c) in &removed {
            self.counts.remove(self.state_of(self.value(c)));
        }
        self.version += 1;
        InsertReport {
            version: self.version,
            changed: removed.into_iter().map(|(k, _)| k).collect(),
            samples: 0,
        }
    }

    fn lookup(&self, key: VoxelKey) -> Option<VoxelEstimate> {
        self.cells.get(key).map(|&c| self.estimate_of(self.value(c)))
    }

    fn prior(&self) -> VoxelEstimate {
        VoxelEstimate {
            probability: 0.5,
            variance: None,
            state: VoxelState::Unknown,
            observed: false,
        }
    }

    fn known_voxels_unsorted(&self) -> Box<dyn Iterator<Item = (VoxelKey, VoxelEstimate)> + '_> {
        Box::new(
            self.cells
                .iter_unsorted()
                .map(|(k, &c)| (k, self.estimate_of(self.value(c)))),
        )
    }

    fn known_count(&self) -> usize {
        self.cells.len()
    }

    fn state_counts(&self) -> StateCounts {
        self.counts
    }

    fn memory_bytes(&self) -> usize {
        self.cells.memory_bytes()
    }

    fn version(&self) -> u64 {
        self.version
    }

    fn snapshot(&self) -> MapSnapshot {
        MapSnapshot::LogOdds {
            params: self.params,
            version: self.version,
            cells: self.cells.iter_sorted(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point;
    use crate::mapping::ScanPoint;

    fn scan(origin: Point, ends: &[Point]) -> Scan {
        Scan {
            origin,
            points: ends
                .iter()
                .map(|&position| ScanPoint {
                    position,
                    noise_var: 1.0,
                })
                .collect(),
        }
    }

    #[test]
    fn matches_hand_computed_rays() {
        let params = LogOddsParams {
            resolution: 0.1,
            ..LogOddsParams::default()
        };
        let mut map = LogOddsMap::new(params).unwrap();
        let (hit, miss) = ((0.7f64 / 0.3).ln() as f32, (0.4f64 / 0.6).ln() as f32);
        // One ray along x from voxel 0 to voxel 5.
        let report = map
            .insert(&scan(
                Point::new(0.05, 0.05, 0.05),
                &[Point::new(0.55, 0.05, 0.05)],
            ))
            .unwrap();
        assert_eq!(
            report.changed,
            (0..6).map(|x| VoxelKey::new(x, 0, 0)).collect::<Vec<_>>()
        );
        for x in 0..5 {
            assert_eq!(map.log_odds(VoxelKey::new(x, 0, 0)), miss);
        }
        assert_eq!(map.log_odds(VoxelKey::new(5, 0, 0)), hit);
        assert_eq!(map.estimate(VoxelKey::new(5, 0, 0)).state, VoxelState::Occupied);
        assert_eq!(map.estimate(VoxelKey::new(2, 0, 0)).state, VoxelState::Free);
        assert_eq!(map.estimate(VoxelKey::new(6, 0, 0)).state, VoxelState::Unknown);
        // Two rays of one scan through the same voxel update it once; a hit beats a miss.
        map.insert(&scan(
            Point::new(0.05, 0.05, 0.05),
            &[Point::new(0.35, 0.05, 0.05), Point::new(0.55, 0.05, 0.05)],
        ))
        .unwrap();
        assert_eq!(map.log_odds(VoxelKey::new(1, 0, 0)), 2.0 * miss);
        assert_eq!(map.log_odds(VoxelKey::new(3, 0, 0)), miss + hit);
        assert_eq!(map.log_odds(VoxelKey::new(5, 0, 0)), 2.0 * hit);
        // Clamps: many hits stop at logit(0.97).
        for _ in 0..10 {
            map.insert(&scan(
                Point::new(0.05, 0.05, 0.05),
                &[Point::new(0.55, 0.05, 0.05)],
            ))
            .unwrap();
        }
        assert_eq!(map.log_odds(VoxelKey::new(5, 0, 0)), (0.97f64 / 0.03).ln() as f32);
        assert_eq!(map.log_odds(VoxelKey::new(0, 0, 0)), (0.12f64 / 0.88).ln() as f32);
        // At the clamps nothing changes, and nothing is reported.
        let report = map
            .insert(&scan(
                Point::new(0.05, 0.05, 0.05),
                &[Point::new(0.55, 0.05, 0.05)],
            ))
            .unwrap();
        assert!(report.changed.is_empty(), "{:?}", report.changed);
    }

    #[test]
    fn rays_beyond_the_range_are_cut_without_a_hit() {
        let params = LogOddsParams {
            resolution: 0.1,
            max_range: 0.3,
            ..LogOddsParams::default()
        };
        let mut map = LogOddsMap::new(params).unwrap();
        map.insert(&scan(
            Point::new(0.05, 0.05, 0.05),
            &[Point::new(0.95, 0.05, 0.05)],
        ))
        .unwrap();
        // Cut at 0.35 m: voxels 0, 1, 2 free, nothing beyond, no hit.
        assert_eq!(map.known_count(), 3);
        assert!(
            map.known_voxels_unsorted()
                .all(|(_, e)| e.state == VoxelState::Free)
        );
    }
}
