//! Map accuracy against ground truth (ALGORITHM.md §12).

use crate::Scene;
use seamap_core::geometry::inside_box;
use seamap_core::mapping::{OccupancyMap, StateFilter, voxels_sorted};

/// How one map scores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scores {
    /// Mean absolute distance of occupied voxel centres to the true surface, metres.
    pub mae: f64,
    /// Root mean square of those distances, metres.
    pub rmse: f64,
    /// Their standard deviation, metres.
    pub sd: f64,
    /// Percentage of occupied voxels within the inlier distance.
    pub precision_pct: f64,
    /// Occupied voxels within the inlier distance (coverage).
    pub inlier_voxels: usize,
    /// Occupied voxels scored (inside the ground-truth box).
    pub occupied_voxels: usize,
}

/// Scores the occupied voxels inside the ground-truth box (padded by the inlier distance)
/// by their centres' exact distances to the nearest ground-truth surface.
pub fn score_map(map: &dyn OccupancyMap, scene: &Scene, inlier_distance: f64) -> Scores {
    let grid = map.grid();
    let (lo, hi) = match scene.scored_region(inlier_distance) {
        Some(region) => region,
        None => {
            return Scores {
                mae: f64::NAN,
                rmse: f64::NAN,
                sd: f64::NAN,
                precision_pct: f64::NAN,
                inlier_voxels: 0,
                occupied_voxels: 0,
            };
        }
    };
    let errors: Vec<f64> = voxels_sorted(map, StateFilter::OCCUPIED)
        .into_iter()
        .map(|(k, _)| grid.key_to_pos(k))
        .filter(|c| inside_box(c, &lo, &hi))
        .map(|c| scene.distance_to_surface(&c))
        .collect();
    let n = errors.len();
    if n == 0 {
        return Scores {
            mae: f64::NAN,
            rmse: f64::NAN,
            sd: f64::NAN,
            precision_pct: 0.0,
            inlier_voxels: 0,
            occupied_voxels: 0,
        };
    }
    let mae = errors.iter().sum::<f64>() / n as f64;
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    let sd = (errors.iter().map(|e| (e - mae).powi(2)).sum::<f64>() / n as f64).sqrt();
    let inliers = errors.iter().filter(|e| **e <= inlier_distance).count();
    Scores {
        mae,
        rmse,
        sd,
        precision_pct: 100.0 * inliers as f64 / n as f64,
        inlier_voxels: inliers,
        occupied_voxels: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SceneObject;
    use seamap_core::geometry::Point;
    use seamap_core::mapping::{LogOddsMap, LogOddsParams, Scan, ScanPoint};

    #[test]
    fn a_map_of_the_ground_truth_scores_perfectly_and_offsets_show() {
        // A log-odds map whose occupied voxels are exactly the voxels of a box's surface.
        let scene = Scene {
            objects: vec![SceneObject::sphere(Point::new(2.0, 0.0, 0.0), 0.3, 0.9, 1)],
            ..Scene::default()
        };
        let res = 0.025;
        let mut map = LogOddsMap::new(LogOddsParams {
            resolution: res,
            ..LogOddsParams::default()
        })
        .unwrap();
        // Hits at voxel centres lying on the sphere (within a hair): rays from the centre of
        // the sphere outwards, so no free-space ray clears another hit.
        let mut points = Vec::new();
        for i in -20i32..=20 {
            for j in -20i32..=20 {
                for k in -20i32..=20 {
                    let c = Point::new(
                        (f64::from(i) + 80.5) * res,
                        (f64::from(j) + 0.5) * res,
                        (f64::from(k) + 0.5) * res,
                    );
                    if scene.distance_to_surface(&c) < 1e-3 {
                        points.push(ScanPoint {
                            position: c,
                            noise_var: 1.0,
                        });
                    }
                }
            }
        }
        assert!(points.len() > 20, "{} surface voxels", points.len());
        map.insert(&Scan {
            origin: Point::new(2.0, 0.0, 0.0),
            points: points.clone(),
        })
        .unwrap();
        let s = score_map(&map, &scene, 2.0 * res);
        assert_eq!(s.occupied_voxels, points.len());
        assert!(
            s.mae < 1e-3 && s.rmse < 1e-3 && s.precision_pct == 100.0 && s.inlier_voxels == points.len(),
            "{s:?}"
        );
        // The same surface pushed 10 cm outwards: every scored voxel is 10 cm off (± half a
        // voxel of quantisation), an outlier.
        let mut off = LogOddsMap::new(LogOddsParams {
            resolution: res,
            ..LogOddsParams::default()
        })
        .unwrap();
        let centre = Point::new(2.0, 0.0, 0.0);
        let pushed: Vec<ScanPoint> = points
            .iter()
            .map(|p| ScanPoint {
                position: centre + (p.position - centre) * (0.4 / 0.3),
                ..*p
            })
            .collect();
        off.insert(&Scan {
            origin: centre,
            points: pushed,
        })
        .unwrap();
        let s = score_map(&off, &scene, 2.0 * res);
        assert!(
            s.occupied_voxels > 0 && s.precision_pct == 0.0 && (s.mae - 0.1).abs() < 0.02,
            "{s:?}"
        );
        assert!(s.rmse >= s.mae, "RMSE is never below MAE");
    }
}
