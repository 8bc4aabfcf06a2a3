//! GP training data from one scan (ALGORITHM.md §10): hits downsampled to the voxel grid
//! (mean position, mean noise) as targets +1, and free-space samples along each ray to a
//! downsampled hit, downsampled the same way, as targets −1.

use rayon::prelude::*;
use rustc_hash::FxHashMap;

use crate::geometry::Point;
use crate::mapping::local_gp::TrainingPoint;
use crate::mapping::{GpParams, Scan, VoxelGrid, VoxelKey};

#[derive(Default, Clone, Copy)]
struct Mean {
    sum: nalgebra::Vector3<f64>,
    noise: f64,
    count: u32,
}

impl Mean {
    fn add(&mut self, p: &Point, noise: f64) {
        self.sum += p.coords;
        self.noise += noise;
        self.count += 1;
    }
}

/// Where the downsampling looks up a voxel's running mean.
enum MeanIndex {
    /// A dense array over the box the samples are known to lie in: rays run along
    /// memory, so lookups stay in cache.
    Dense {
        lo: VoxelKey,
        dims: [usize; 3],
        slots: Vec<u32>,
    },
    /// A hash table, for boxes too large to allocate.
    Hashed(FxHashMap<VoxelKey, u32>),
}

/// Largest box, in voxels, given a dense index (16 MiB of slots).
const MAX_DENSE_VOXELS: usize = 1 << 22;

impl MeanIndex {
    fn new(lo: VoxelKey, hi: VoxelKey) -> Self {
        let dims = [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z].map(|d| d as usize + 1);
        if dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .is_some_and(|v| v <= MAX_DENSE_VOXELS)
        {
            MeanIndex::Dense {
                lo,
                dims,
                slots: vec![u32::MAX; dims[0] * dims[1] * dims[2]],
            }
        } else {
            MeanIndex::Hashed(FxHashMap::default())
        }
    }

    /// The slot of `key`; `u32::MAX` when new (the caller fills it).
    #[inline]
    fn slot(&mut self, key: VoxelKey) -> &mut u32 {
        match self {
            MeanIndex::Dense { lo, dims, slots } => {
                let (x, y, z) = (
                    (key.x - lo.x) as usize,
                    (key.y - lo.y) as usize,
                    (key.z - lo.z) as usize,
                );
                &mut slots[(z * dims[1] + y) * dims[0] + x]
            }
            MeanIndex::Hashed(map) => map.entry(key).or_insert(u32::MAX),
        }
    }
}

/// Running sums per voxel of samples that all lie in a key box.
struct Accumulator<'a> {
    grid: &'a VoxelGrid,
    lo: VoxelKey,
    hi: VoxelKey,
    index: MeanIndex,
    cells: Vec<(VoxelKey, Mean)>,
}

impl<'a> Accumulator<'a> {
    fn new(grid: &'a VoxelGrid, lo: VoxelKey, hi: VoxelKey) -> Self {
        // One voxel of margin, so rounding never takes a sample out of the box.
        let (lo, hi) = (lo.offset(-1, -1, -1), hi.offset(1, 1, 1));
        Self {
            grid,
            lo,
            hi,
            index: MeanIndex::new(lo, hi),
            cells: Vec::new(),
        }
    }

    #[inline]
    fn add(&mut self, p: Point, noise: f64) {
        let Some(key) = self.grid.pos_to_key(&p) else {
            return;
        };
        let (lo, hi) = (self.lo, self.hi);
        let key = VoxelKey::new(
            key.x.clamp(lo.x, hi.x),
            key.y.clamp(lo.y, hi.y),
            key.z.clamp(lo.z, hi.z),
        );
        let slot = self.index.slot(key);
        if *slot == u32::MAX {
            *slot = self.cells.len() as u32;
            self.cells.push((key, Mean::default()));
        }
        self.cells[*slot as usize].1.add(&p, noise);
    }

    /// The sums, sorted by voxel key (so results never depend on hash order).
    fn finish(mut self) -> Vec<(VoxelKey, Mean)> {
        self.cells.sort_unstable_by_key(|(k, _)| *k);
        self.cells
    }
}

/// Two sorted lists of sums as one, adding the sums of a voxel in both (`a`'s first).
fn merge_sums(a: Vec<(VoxelKey, Mean)>, b: Vec<(VoxelKey, Mean)>) -> Vec<(VoxelKey, Mean)> {
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut a, mut b) = (a.into_iter().peekable(), b.into_iter().peekable());
    loop {
        let next = match (a.peek(), b.peek()) {
            (Some(x), Some(y)) if x.0 == y.0 => {
                let ((k, mut m), (_, n)) = (a.next().expect("peeked"), b.next().expect("peeked"));
                m.sum += n.sum;
                m.noise += n.noise;
                m.count += n.count;
                (k, m)
            }
            (Some(x), Some(y)) if x.0 < y.0 => a.next().expect("peeked"),
            (Some(_), Some(_)) | (None, Some(_)) => b.next().expect("peeked"),
            (Some(_), None) => a.next().expect("peeked"),
            (None, None) => break,
        };
        out.push(next);
    }
    out
}

/// Mean position and mean noise of each voxel's sums.
fn means(sums: Vec<(VoxelKey, Mean)>) -> Vec<(VoxelKey, Point, f64)> {
    sums.into_iter()
        .map(|(k, m)| {
            (
                k,
                Point::from(m.sum / f64::from(m.count)),
                m.noise / f64::from(m.count),
            )
        })
        .collect()
}

/// Adds points every `step` metres from `origin` towards each hit, stopping short of it,
/// each with its hit's noise.
fn add_free_samples(acc: &mut Accumulator, hits: &[(VoxelKey, Point, f64)], origin: Point, step: f64) {
    for (_, hit, noise) in hits {
        let d = hit - origin;
        let length = d.norm();
        if length == 0.0 {
            continue;
        }
        let dir = d / length;
        let mut k = 1.0;
        while k * step < length {
            acc.add(origin + dir * (k * step), *noise);
            k += 1.0;
        }
    }
}

/// Free samples are generated in this many fixed parts of the hit list, in parallel; the
/// parts' sums are merged in order, so the result depends on this constant only, never
/// on the thread count.
const FREE_SAMPLE_PARTS: usize = 4;

/// The smallest key box holding every key.
fn key_box(keys: impl Iterator<Item = VoxelKey>) -> Option<(VoxelKey, VoxelKey)> {
    keys.fold(None, |acc, k| {
        let (lo, hi) = acc.unwrap_or((k, k));
        Some((
            VoxelKey::new(lo.x.min(k.x), lo.y.min(k.y), lo.z.min(k.z)),
            VoxelKey::new(hi.x.max(k.x), hi.y.max(k.y), hi.z.max(k.z)),
        ))
    })
}

/// The training points of a scan, each with its voxel key, sorted by key (hits before
/// free samples of the same voxel).
pub(crate) fn training_points(
    scan: &Scan,
    grid: &VoxelGrid,
    params: &GpParams,
) -> Vec<(VoxelKey, TrainingPoint)> {
    let o = scan.origin;
    let noise_of = |n: f64| params.uniform_noise.unwrap_or(n);
    // §10: hits are downsampled first, then each voxel mean within range is a target.
    // Scans are validated, so every point and the origin have keys.
    let Some((lo, hi)) = key_box(scan.points.iter().filter_map(|p| grid.pos_to_key(&p.position))) else {
        return Vec::new();
    };
    let mut acc = Accumulator::new(grid, lo, hi);
    for p in &scan.points {
        acc.add(p.position, noise_of(p.noise_var));
    }
    let hits: Vec<(VoxelKey, Point, f64)> = means(acc.finish())
        .into_iter()
        .filter(|(_, p, _)| (p - o).norm() <= params.max_range)
        .collect();
    // Free samples lie between the origin and the hits: inside the box of both.
    let Some((lo, hi)) = key_box([lo, hi].into_iter().chain(grid.pos_to_key(&o))) else {
        return Vec::new();
    };
    let part = hits.len().div_ceil(FREE_SAMPLE_PARTS).max(1);
    let parts: Vec<Vec<(VoxelKey, Mean)>> = hits
        .par_chunks(part)
        .map(|chunk| {
            let mut acc = Accumulator::new(grid, lo, hi);
            add_free_samples(&mut acc, chunk, o, params.free_resolution);
            acc.finish()
        })
        .collect();
    let free = means(parts.into_iter().reduce(merge_sums).unwrap_or_default());
    // Merge the two sorted lists; a voxel's hit comes before its free sample.
    let point = |(key, position, noise_var): (VoxelKey, Point, f64), target| {
        (
            key,
            TrainingPoint {
                position,
                target,
                noise_var,
            },
        )
    };
    let mut out: Vec<(VoxelKey, TrainingPoint)> = Vec::with_capacity(hits.len() + free.len());
    let (mut h, mut f) = (hits.into_iter().peekable(), free.into_iter().peekable());
    loop {
        let take_hit = match (h.peek(), f.peek()) {
            (Some(a), Some(b)) => a.0 <= b.0,
            (Some(_), None) => true,
            (None, Some(_)) => false,
            (None, None) => break,
        };
        out.push(if take_hit {
            point(h.next().expect("peeked"), 1.0)
        } else {
            point(f.next().expect("peeked"), -1.0)
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::ScanPoint;

    #[test]
    fn hits_are_averaged_per_voxel_and_rays_sampled_short_of_the_hit() {
        let grid = VoxelGrid::new(0.1);
        let params = GpParams {
            free_resolution: 0.1,
            ..GpParams::tank()
        };
        let scan = Scan {
            origin: Point::new(0.05, 0.05, 0.05),
            points: vec![
                ScanPoint {
                    position: Point::new(0.52, 0.05, 0.05),
                    noise_var: 0.1,
                },
                ScanPoint {
                    position: Point::new(0.58, 0.05, 0.05),
                    noise_var: 0.3,
                },
                // Beyond the 3 m range: ignored.
                ScanPoint {
                    position: Point::new(3.5, 0.05, 0.05),
                    noise_var: 0.1,
                },
            ],
        };
        let t = training_points(&scan, &grid, &params);
        let hits: Vec<_> = t.iter().filter(|(_, p)| p.target > 0.0).collect();
        assert_eq!(hits.len(), 1);
        assert_eq!(hits[0].0, VoxelKey::new(5, 0, 0));
        assert!((hits[0].1.position.x - 0.55).abs() < 1e-12 && (hits[0].1.noise_var - 0.2).abs() < 1e-12);
        // The hit is 0.5 m out: free samples at 0.1 … 0.4 m, one per voxel 1 … 4.
        let free: Vec<VoxelKey> = t
            .iter()
            .filter(|(_, p)| p.target < 0.0)
            .map(|(k, _)| *k)
            .collect();
        assert_eq!(free, (1..5).map(|x| VoxelKey::new(x, 0, 0)).collect::<Vec<_>>());
        assert!(
            t.iter()
                .filter(|(_, p)| p.target < 0.0)
                .all(|(_, p)| (p.noise_var - 0.2).abs() < 1e-12)
        );
        // Plain GP: one noise for all.
        let gp = training_points(&scan, &grid, &params.plain_gp());
        assert!(gp.iter().all(|(_, p)| p.noise_var == 0.01));
    }
}
