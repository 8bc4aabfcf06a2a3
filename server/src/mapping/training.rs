//! GP training data from one scan (ALGORITHM.md §10): hits downsampled to the voxel grid
//! (mean position, mean noise) as targets +1, and free-space samples along each ray to a
//! downsampled hit, downsampled the same way, as targets −1.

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

/// Means per voxel, sorted by voxel key (so results never depend on hash order).
fn downsample(points: impl Iterator<Item = (Point, f64)>, grid: &VoxelGrid) -> Vec<(VoxelKey, Point, f64)> {
    let mut cells: FxHashMap<VoxelKey, Mean> = FxHashMap::default();
    for (p, noise) in points {
        if let Some(key) = grid.pos_to_key(&p) {
            cells.entry(key).or_default().add(&p, noise);
        }
    }
    let mut out: Vec<(VoxelKey, Point, f64)> = cells
        .into_iter()
        .map(|(k, m)| {
            (
                k,
                Point::from(m.sum / f64::from(m.count)),
                m.noise / f64::from(m.count),
            )
        })
        .collect();
    out.sort_by_key(|(k, _, _)| *k);
    out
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
    let hits = downsample(
        scan.points
            .iter()
            .filter(|p| (p.position - o).norm() <= params.max_range)
            .map(|p| (p.position, noise_of(p.noise_var))),
        grid,
    );
    let free_samples = hits.iter().flat_map(|(_, hit, noise)| {
        let d = hit - o;
        let length = d.norm();
        let dir = if length > 0.0 { d / length } else { d };
        (1..)
            .map(move |k| f64::from(k) * params.free_resolution)
            .take_while(move |t| *t < length)
            .map(move |t| (o + dir * t, *noise))
    });
    let free = downsample(free_samples, grid);
    let mut out: Vec<(VoxelKey, TrainingPoint)> = Vec::with_capacity(hits.len() + free.len());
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
    out.extend(hits.into_iter().map(|h| point(h, 1.0)));
    out.extend(free.into_iter().map(|f| point(f, -1.0)));
    out.sort_by(|a, b| a.0.cmp(&b.0).then(b.1.target.total_cmp(&a.1.target)));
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
