//! Map accuracy against ground truth (ALGORITHM.md §12), and completeness and F-score as
//! in Tanks and Temples (Knapitsch et al. 2017).

use std::collections::HashMap;

use crate::{Scene, SurfaceSample};
use seamap_core::geometry::{Point, inside_box};
use seamap_core::mapping::{OccupancyMap, StateFilter, voxels_sorted};

/// How one map scores.
#[derive(Debug, Clone, PartialEq)]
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
    /// Percentage of the true surface inside the scored box that lies within the inlier
    /// distance of an occupied voxel's centre (Tanks and Temples' recall).
    pub completeness_pct: f64,
    /// The harmonic mean of precision and completeness, percent.
    pub f_score_pct: f64,
    /// Completeness (percent) of each ground-truth object with surface inside the scored
    /// region, by name in scene order: which parts of a structure the map reaches.
    pub completeness_by_object: Vec<(String, f64)>,
}

/// Scores the occupied voxels of a map: see [`score_voxels`].
pub fn score_map(map: &dyn OccupancyMap, scene: &Scene, inlier_distance: f64) -> Scores {
    let grid = map.grid();
    let centres: Vec<Point> = voxels_sorted(map, StateFilter::OCCUPIED)
        .into_iter()
        .map(|(k, _)| grid.key_to_pos(k))
        .collect();
    score_voxels(&centres, grid.resolution(), scene, inlier_distance)
}

/// Scores occupied voxel centres (map frame) of a map at `resolution` metres:
/// - accuracy (MAE, RMSE, SD) and precision from the exact distance of each centre inside
///   the scored region (the scene's scored box, or the ground truth's bounds grown by the
///   inlier distance) to the nearest ground-truth surface;
/// - completeness from samples of the true surfaces inside that region, one voxel pitch
///   apart and weighted by the area each stands for: the share of that area within the
///   inlier distance of any occupied centre, over all of them and object by object.
pub fn score_voxels(centres: &[Point], resolution: f64, scene: &Scene, inlier_distance: f64) -> Scores {
    let Some(region) = scene.scored_region(inlier_distance) else {
        return Scores {
            mae: f64::NAN,
            rmse: f64::NAN,
            sd: f64::NAN,
            precision_pct: f64::NAN,
            inlier_voxels: 0,
            occupied_voxels: 0,
            completeness_pct: f64::NAN,
            f_score_pct: f64::NAN,
            completeness_by_object: Vec::new(),
        };
    };
    let (lo, hi) = region;
    let errors: Vec<f64> = centres
        .iter()
        .filter(|c| inside_box(c, &lo, &hi))
        .map(|c| scene.distance_to_surface(c))
        .collect();
    let samples = scene.surface_samples(resolution, &region);
    let reached = reached_samples(centres, &samples, inlier_distance);
    let completeness_pct = share_pct(samples.iter().zip(&reached));
    let completeness_by_object = scene
        .objects
        .iter()
        .enumerate()
        .filter_map(|(i, o)| {
            let pct = share_pct(samples.iter().zip(&reached).filter(|(s, _)| s.object == i));
            (!pct.is_nan()).then(|| (o.name.clone(), pct))
        })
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
            completeness_pct,
            f_score_pct: 0.0,
            completeness_by_object,
        };
    }
    let mae = errors.iter().sum::<f64>() / n as f64;
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    let sd = (errors.iter().map(|e| (e - mae).powi(2)).sum::<f64>() / n as f64).sqrt();
    let inliers = errors.iter().filter(|e| **e <= inlier_distance).count();
    let precision_pct = 100.0 * inliers as f64 / n as f64;
    Scores {
        mae,
        rmse,
        sd,
        precision_pct,
        inlier_voxels: inliers,
        occupied_voxels: n,
        completeness_pct,
        f_score_pct: f_score(precision_pct, completeness_pct),
        completeness_by_object,
    }
}

/// Harmonic mean of two percentages; 0 when both are.
fn f_score(precision: f64, completeness: f64) -> f64 {
    if precision + completeness > 0.0 {
        2.0 * precision * completeness / (precision + completeness)
    } else {
        0.0
    }
}

/// The area share (percent) of the reached samples; NaN without any area.
fn share_pct<'a>(samples: impl Iterator<Item = (&'a SurfaceSample, &'a bool)>) -> f64 {
    // Folds from +0: an empty float sum is −0, which would print as "-0.0".
    let (covered, total) = samples.fold((0.0, 0.0), |(c, t), (s, reached)| {
        (if *reached { c + s.area } else { c }, t + s.area)
    });
    if total > 0.0 {
        100.0 * covered / total
    } else {
        f64::NAN
    }
}

/// For each sample, whether a centre lies within `reach` of it.
fn reached_samples(centres: &[Point], samples: &[SurfaceSample], reach: f64) -> Vec<bool> {
    // Centres bucketed in cubes of edge `reach`: a centre within reach of a sample lies in
    // the sample's cube or one of its 26 neighbours.
    let cell = |p: &Point| [0, 1, 2].map(|a| (p[a] / reach).floor() as i64);
    let mut buckets: HashMap<[i64; 3], Vec<Point>> = HashMap::new();
    for c in centres {
        buckets.entry(cell(c)).or_default().push(*c);
    }
    let reached = |p: &Point| {
        let [x, y, z] = cell(p);
        (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                (-1..=1).any(|dz| {
                    buckets
                        .get(&[x + dx, y + dy, z + dz])
                        .is_some_and(|b| b.iter().any(|c| (c - p).norm() <= reach))
                })
            })
        })
    };
    samples.iter().map(|s| reached(&s.position)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SceneObject;
    use seamap_core::mapping::{LogOddsMap, LogOddsParams, Scan, ScanPoint};

    fn log_odds_map(resolution: f64) -> LogOddsMap {
        LogOddsMap::new(LogOddsParams {
            resolution,
            ..LogOddsParams::default()
        })
        .unwrap()
    }

    #[test]
    fn a_map_of_the_ground_truth_scores_perfectly_and_offsets_show() {
        // A log-odds map whose occupied voxels are exactly the voxels of a box's surface.
        let scene = Scene {
            objects: vec![SceneObject::sphere(Point::new(2.0, 0.0, 0.0), 0.3, 0.9, 1)],
            ..Scene::default()
        };
        let res = 0.025;
        let mut map = log_odds_map(res);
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
        let mut off = log_odds_map(res);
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
        assert_eq!(
            s.completeness_pct, 0.0,
            "nothing within reach of the true surface"
        );
        assert_eq!(s.f_score_pct, 0.0);
    }

    /// The centres of the voxels a sphere's surface passes through (centre within half a
    /// voxel's diagonal of it), on a grid of `res` with a voxel corner at the origin.
    fn surface_voxels(scene: &Scene, centre: Point, radius: f64, res: f64) -> Vec<Point> {
        let n = (radius / res).ceil() as i32 + 2;
        let c0 = centre.map(|v| (v / res).floor());
        let mut out = Vec::new();
        for i in -n..=n {
            for j in -n..=n {
                for k in -n..=n {
                    let c = Point::new(
                        (c0.x + f64::from(i) + 0.5) * res,
                        (c0.y + f64::from(j) + 0.5) * res,
                        (c0.z + f64::from(k) + 0.5) * res,
                    );
                    if scene.distance_to_surface(&c) <= 0.5 * 3f64.sqrt() * res {
                        out.push(c);
                    }
                }
            }
        }
        out
    }

    #[test]
    fn completeness_is_the_share_of_the_surface_a_map_reaches() {
        let (centre, radius, res) = (Point::new(3.0, 0.4, -0.2), 1.0, 0.025);
        let scene = Scene {
            objects: vec![SceneObject::sphere(centre, radius, 0.9, 1)],
            ..Scene::default()
        };
        let inlier = 2.0 * res;
        // Every voxel the surface passes through: each surface point lies in one, within
        // half a diagonal of its centre.
        let all = surface_voxels(&scene, centre, radius, res);
        let s = score_voxels(&all, res, &scene, inlier);
        assert_eq!(s.occupied_voxels, all.len());
        assert!(
            s.precision_pct == 100.0 && s.completeness_pct == 100.0 && s.f_score_pct == 100.0,
            "{s:?}"
        );
        // The upper half: half the sphere, and the band below the equator within reach of
        // its lowest centres (z ≥ res/2, so at most inlier − res/2 below: 1.9 % of the area).
        let upper: Vec<Point> = all.iter().copied().filter(|c| c.z > centre.z).collect();
        let s = score_voxels(&upper, res, &scene, inlier);
        let band = 100.0 * (inlier - 0.5 * res) / (2.0 * radius);
        assert!(
            s.completeness_pct > 50.0 && s.completeness_pct < 50.0 + band + 0.2,
            "{s:?}, band {band:.2} %"
        );
        assert_eq!(s.precision_pct, 100.0);
        let f = 2.0 * s.completeness_pct * 100.0 / (s.completeness_pct + 100.0);
        assert!((s.f_score_pct - f).abs() < 1e-9, "{s:?}");
        // Outliers lower precision but not completeness.
        let mut noisy = upper.clone();
        noisy.extend(upper.iter().map(|c| centre + (c - centre) * 0.8)); // 20 cm inside
        let t = score_voxels(&noisy, res, &scene, inlier);
        assert!(
            (t.precision_pct - 50.0).abs() < 1e-9 && t.completeness_pct == s.completeness_pct,
            "{t:?}"
        );
        // Nothing mapped: no precision to speak of, no completeness.
        let none = score_voxels(&[], res, &scene, inlier);
        assert!(
            none.completeness_pct == 0.0 && none.f_score_pct == 0.0,
            "{none:?}"
        );
    }

    #[test]
    fn completeness_by_object_names_the_part_a_map_reaches_and_the_part_it_misses() {
        let (a, b) = (Point::new(2.0, -0.6, 0.0), Point::new(2.0, 0.6, 0.0));
        let scene = Scene {
            objects: vec![
                SceneObject::sphere(a, 0.2, 0.9, 1),
                SceneObject::sphere(b, 0.2, 0.9, 2),
            ],
            ..Scene::default()
        };
        let res = 0.025;
        let mut map = log_odds_map(res);
        let points = surface_voxels(&scene, a, 0.2, res)
            .into_iter()
            .map(|position| ScanPoint {
                position,
                noise_var: 1.0,
            })
            .collect();
        map.insert(&Scan { origin: a, points }).unwrap();
        let scores = score_map(&map, &scene, 2.0 * res);
        let by_object = &scores.completeness_by_object;
        assert_eq!(by_object.len(), 2, "{by_object:?}");
        assert_eq!(by_object[0].0, "sphere 1");
        assert!(by_object[0].1 > 99.0, "{by_object:?}");
        assert_eq!(by_object[1], ("sphere 2".to_owned(), 0.0));
        let overall = scores.completeness_pct;
        assert!(
            (overall - 0.5 * by_object[0].1).abs() < 1.0,
            "{overall} {by_object:?}"
        );
    }
}
