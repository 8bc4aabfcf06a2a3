//! The GP occupancy map (GPC, and plain GP with one noise): block-local GPs per scan,
//! fused into every voxel by a nested BCM (ALGORITHM.md §10).

use rayon::prelude::*;

use crate::error::FieldError;
use crate::mapping::bcm::{BcmCell, BcmTerm};
use crate::mapping::chunk_grid::ChunkGrid;
use crate::mapping::local_gp::{Matern32, TrainingPoint, predict_all};
use crate::mapping::scan_terms::Terms;
use crate::mapping::training::training_points;
use crate::mapping::{
    Backend, GpParams, InsertReport, MapSnapshot, OccupancyMap, Scan, ScanTerms, StateCounts, TermChange,
    TermSign, VoxelEstimate, VoxelGrid, VoxelKey, VoxelState,
};

/// Posterior variances are kept at least this large, so a numerically zero variance never
/// turns into an infinite precision.
const MIN_PREDICTED_VAR: f64 = 1e-9;

/// A GP occupancy map. Training and prediction run block by block in parallel (rayon);
/// predictions are fused in block order, and the BCM's sums are exact (`bcm.rs`), so the
/// map is identical for any thread count and any order of its keyframes.
#[derive(Debug, Clone)]
pub struct GpcMap {
    params: GpParams,
    grid: VoxelGrid,
    cells: ChunkGrid<BcmCell>,
    counts: StateCounts,
    version: u64,
}

impl GpcMap {
    /// An empty map; the parameters are validated.
    pub fn new(params: GpParams) -> Result<Self, FieldError> {
        params.validate()?;
        Ok(Self {
            params,
            grid: VoxelGrid::new(params.resolution),
            cells: ChunkGrid::new(),
            counts: StateCounts::default(),
            version: 0,
        })
    }

    /// Its parameters.
    pub fn params(&self) -> &GpParams {
        &self.params
    }

    pub(crate) fn restore(
        params: GpParams,
        version: u64,
        cells: &[(VoxelKey, BcmCell)],
    ) -> Result<Self, FieldError> {
        let mut map = Self::new(params)?;
        for (i, &(key, cell)) in cells.iter().enumerate() {
            if !(cell.eta.is_finite() && cell.lambda(&params) > 0.0 && cell.terms > 0) {
                return Err(FieldError::new(
                    "map snapshot",
                    format!("cells[{i}]"),
                    format_args!("{cell:?} is not a valid cell"),
                ));
            }
            map.cells.set(key, cell);
        }
        map.cells.end_change_set();
        for (_, cell) in map.cells.iter_unsorted() {
            map.counts.add(cell.state(&params));
        }
        map.version = version;
        Ok(map)
    }

    fn estimate_of(&self, cell: &BcmCell) -> VoxelEstimate {
        VoxelEstimate {
            probability: cell.probability(&self.params),
            variance: Some(cell.variance(&self.params)),
            state: cell.state(&self.params),
            observed: true,
        }
    }

    /// Appends the voxels a block's GP predicts: its own and its 6 face-neighbour blocks'.
    fn test_voxels(&self, block: VoxelKey, out: &mut Vec<VoxelKey>) {
        let side = 1i32 << (self.params.block_depth - 1);
        for b in std::iter::once(block).chain(block.face_neighbours()) {
            let base = VoxelKey::new(b.x * side, b.y * side, b.z * side);
            for i in 0..side {
                for j in 0..side {
                    for k in 0..side {
                        out.push(base.offset(i, j, k));
                    }
                }
            }
        }
    }
}

impl OccupancyMap for GpcMap {
    fn backend(&self) -> Backend {
        if self.params.uniform_noise.is_some() {
            Backend::Gp
        } else {
            Backend::Gpc
        }
    }

    fn grid(&self) -> VoxelGrid {
        self.grid
    }

    fn terms(&self, scan: &Scan) -> Result<ScanTerms, FieldError> {
        scan.validate_for(&self.grid)?;
        let shift = self.params.block_depth - 1;
        let block_of = |k: VoxelKey| VoxelKey::new(k.x >> shift, k.y >> shift, k.z >> shift);
        let mut training = training_points(scan, &self.grid, &self.params);
        if shift > 0 {
            training.sort_by_key(|(k, _)| block_of(*k));
        }
        let points: Vec<TrainingPoint> = training.iter().map(|(_, p)| *p).collect();
        // Runs of equal block keys: one GP each.
        let mut blocks: Vec<(VoxelKey, usize, usize)> = Vec::new();
        for (i, (key, _)) in training.iter().enumerate() {
            let b = block_of(*key);
            match blocks.last_mut() {
                Some((last, _, end)) if *last == b => *end = i + 1,
                _ => blocks.push((b, i, i + 1)),
            }
        }
        let kernel = Matern32 {
            sf2: self.params.sf2,
            ell: self.params.ell,
        };
        // Blocks go to rayon in runs, each run collecting into one buffer; the runs are
        // concatenated in block order, so the terms are the same for any thread count.
        const BLOCKS_PER_TASK: usize = 128;
        let runs: Vec<Vec<(VoxelKey, BcmTerm)>> = blocks
            .par_chunks(BLOCKS_PER_TASK)
            .map(|run| {
                let (mut keys, mut tests, mut raw) = (Vec::new(), Vec::new(), Vec::new());
                let mut out = Vec::with_capacity(run.len() * 7);
                for &(block, start, end) in run {
                    keys.clear();
                    self.test_voxels(block, &mut keys);
                    tests.clear();
                    tests.extend(keys.iter().map(|k| self.grid.key_to_pos(*k)));
                    raw.clear();
                    predict_all(kernel, &points[start..end], &tests, &mut raw);
                    out.extend(raw.iter().map(|&(t, mean, var)| {
                        (
                            keys[t],
                            BcmTerm::of(mean, var.max(MIN_PREDICTED_VAR), &self.params),
                        )
                    }));
                }
                out
            })
            .collect();
        Ok(ScanTerms {
            terms: Terms::Gp(runs.concat()),
            samples: points.len(),
        })
    }

    fn apply(&mut self, changes: &[TermChange<'_>]) -> InsertReport {
        let mut samples = 0;
        for change in changes {
            let Terms::Gp(terms) = &change.terms.terms else {
                panic!("log-odds terms applied to a GP map");
            };
            samples += change.terms.samples;
            for &(key, term) in terms {
                if change.skips(&self.grid, key) {
                    continue;
                }
                let cell = self.cells.touch(key, BcmCell::default());
                match change.sign {
                    TermSign::Add => cell.add(term),
                    TermSign::Remove => cell.subtract(term),
                }
            }
        }
        let firsts = self.cells.end_change_set();
        let mut emptied = Vec::new();
        let mut changed = Vec::with_capacity(firsts.len());
        for (key, old) in firsts {
            if let Some(old) = old {
                self.counts.remove(old.state(&self.params));
            }
            let cell = self.cells.get(key).expect("written cells are known");
            if cell.terms == 0 {
                // Every term it held came out: unobserved again.
                emptied.push(key);
            } else {
                self.counts.add(cell.state(&self.params));
            }
            changed.push(key);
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
        for (_, cell) in &removed {
            self.counts.remove(cell.state(&self.params));
        }
        self.version += 1;
        InsertReport {
            version: self.version,
            changed: removed.into_iter().map(|(k, _)| k).collect(),
            samples: 0,
        }
    }

    fn lookup(&self, key: VoxelKey) -> Option<VoxelEstimate> {
        self.cells.get(key).map(|c| self.estimate_of(c))
    }

    fn prior(&self) -> VoxelEstimate {
        VoxelEstimate {
            probability: 0.5,
            variance: Some(self.params.max_var),
            state: VoxelState::Unknown,
            observed: false,
        }
    }

    fn known_voxels_unsorted(&self) -> Box<dyn Iterator<Item = (VoxelKey, VoxelEstimate)> + '_> {
        Box::new(self.cells.iter_unsorted().map(|(k, c)| (k, self.estimate_of(c))))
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
        MapSnapshot::Gp {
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
    use crate::rng::SeededRng;

    /// A noisy patch of wall 1.5 m ahead, as one keyframe.
    fn wall_scan(seed: u64, noise_var: f64) -> Scan {
        let mut rng = SeededRng::new(seed);
        let points = (0..600)
            .map(|_| ScanPoint {
                position: Point::new(
                    1.5 + 0.005 * rng.normal(),
                    -0.3 + 0.6 * rng.uniform(),
                    -0.2 + 0.4 * rng.uniform(),
                ),
                noise_var,
            })
            .collect();
        Scan {
            origin: Point::new(0.0, 0.0, 0.0),
            points,
        }
    }

    #[test]
    fn the_map_is_identical_whatever_the_thread_count() {
        let build = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut map = GpcMap::new(GpParams {
                    block_depth: 2,
                    ..GpParams::tank()
                })
                .unwrap();
                for seed in 0..3 {
                    map.insert(&wall_scan(seed, 0.05)).unwrap();
                }
                map.snapshot()
            })
        };
        let one = build(1);
        assert_eq!(one, build(2));
        assert_eq!(one, build(4));
    }

    #[test]
    fn a_refused_scan_leaves_the_map_unchanged() {
        let mut map = GpcMap::new(GpParams::tank()).unwrap();
        map.insert(&wall_scan(1, 0.05)).unwrap();
        let before = map.snapshot();
        let mut bad = wall_scan(2, 0.05);
        bad.points[17].position.y = f64::NAN;
        assert_eq!(map.insert(&bad).unwrap_err().field, "points[17].position");
        bad.points[17].position.y = 0.0;
        bad.points[3].noise_var = 0.0;
        assert_eq!(map.insert(&bad).unwrap_err().field, "points[3].noise_var");
        assert_eq!(map.snapshot(), before);
        assert_eq!(map.version(), 1);
    }

    #[test]
    fn confident_points_weigh_more_and_the_gp_baseline_ignores_confidence() {
        let wall = VoxelKey::new(60, 0, 0);
        let eta = |params: GpParams, noise| {
            let mut map = GpcMap::new(params).unwrap();
            map.insert(&wall_scan(1, noise)).unwrap();
            map.cells.get(wall).map(|c| c.eta).unwrap()
        };
        let (sure, unsure) = (eta(GpParams::tank(), 0.05), eta(GpParams::tank(), 2.0));
        assert!(sure > 2.0 * unsure && unsure > 0.0, "{sure} vs {unsure}");
        let gp = GpParams::tank().plain_gp();
        assert_eq!(eta(gp, 0.05), eta(gp, 2.0));
    }

    #[test]
    fn inserts_report_their_changes_and_bump_the_version() {
        let mut map = GpcMap::new(GpParams::tank()).unwrap();
        let first = map.insert(&wall_scan(1, 0.05)).unwrap();
        assert_eq!(first.version, 1);
        assert_eq!(
            first.changed.len(),
            map.known_count(),
            "a first insert changes every voxel it knows"
        );
        let mut unique = first.changed.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), first.changed.len(), "each voxel once");
        let second = map
            .insert(&Scan {
                origin: Point::origin(),
                points: wall_scan(1, 0.05).points[..10].to_vec(),
            })
            .unwrap();
        assert_eq!(second.version, 2);
        assert!(!second.changed.is_empty() && second.changed.len() < first.changed.len());
        // Every changed voxel is one the second scan's GPs predicted: near its 10 rays.
        assert!(second.changed.iter().all(|k| k.x <= 62));
    }
}
