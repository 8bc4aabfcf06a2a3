//! The single-sonar baseline "GP S RGB" (Collado-Gonzalez et al. 2025; ALGORITHM.md §11):
//! horizontal sonar and camera only.
//!
//! First return per beam → clusters in the sonar plane (DBSCAN) → each return's elevation
//! arc into the image → each ROI instance takes the nearest cluster whose arcs touch it →
//! every instance pixel in a touched column gets that column's mean camera depth.

use std::collections::BTreeMap;

use crate::fusion::camera_view::{CameraView, PixelSet};
use crate::fusion::elevation_arc::project_arcs;
use crate::fusion::image_expansion::{Expansion, Line, expand};
use crate::fusion::{ClusterParams, SonarFeature};
use crate::geometry::Point;
use crate::sensors::SonarMount;

/// Points (vehicle frame) and the number of clusters found.
pub(crate) fn fuse_single_sonar(
    first_returns: &[SonarFeature],
    mount: &SonarMount,
    view: &CameraView,
    cluster: &ClusterParams,
    elevation_samples: usize,
) -> (Vec<Point>, usize) {
    let plane: Vec<[f64; 2]> = first_returns
        .iter()
        .map(|f| [f.range * f.bearing.cos(), f.range * f.bearing.sin()])
        .collect();
    let (labels, clusters) = dbscan(&plane, cluster.radius, cluster.min_points);
    let clustered: Vec<usize> = (0..first_returns.len())
        .filter(|&k| labels[k].is_some())
        .collect();
    let features: Vec<SonarFeature> = clustered.iter().map(|&k| first_returns[k]).collect();
    let arcs = project_arcs(&features, mount, view, elevation_samples);

    // Mean forward distance of each cluster, in the sonar plane.
    let mut forward = vec![(0.0, 0usize); clusters];
    for (k, p) in plane.iter().enumerate() {
        if let Some(c) = labels[k] {
            forward[c].0 += p[0];
            forward[c].1 += 1;
        }
    }
    let cluster_of = |sample_feature: usize| labels[clustered[sample_feature]].expect("clustered");
    // Each instance takes the touching cluster with the smallest mean forward distance.
    let mut chosen: BTreeMap<u16, usize> = BTreeMap::new();
    for s in &arcs.inside {
        let c = cluster_of(s.feature);
        let mean = |c: usize| forward[c].0 / forward[c].1 as f64;
        chosen
            .entry(s.hit.label)
            .and_modify(|best| {
                if mean(c) < mean(*best) {
                    *best = c
                }
            })
            .or_insert(c);
    }
    let mask = view.mask();
    let mut taken = PixelSet::new(mask.width(), mask.height());
    let mut points = Vec::new();
    for (instance, c) in chosen {
        let samples: Vec<_> = arcs
            .inside
            .iter()
            .filter(|s| s.hit.label == instance && cluster_of(s.feature) == c)
            .copied()
            .collect();
        let how = Expansion {
            line: Line::Column,
            per_instance: true,
            exclude: None,
        };
        points.extend(expand(&samples, how, view, &mut taken));
    }
    (points, clusters)
}

/// DBSCAN over 2-D points: a cluster label per point (`None` for noise) and the number of
/// clusters. A point is core when at least `min_points` points (itself included) lie
/// within `radius`.
fn dbscan(points: &[[f64; 2]], radius: f64, min_points: usize) -> (Vec<Option<usize>>, usize) {
    let r2 = radius * radius;
    let neighbours = |i: usize| -> Vec<usize> {
        let p = points[i];
        (0..points.len())
            .filter(|&j| (points[j][0] - p[0]).powi(2) + (points[j][1] - p[1]).powi(2) <= r2)
            .collect()
    };
    let mut labels: Vec<Option<usize>> = vec![None; points.len()];
    let mut visited = vec![false; points.len()];
    let mut clusters = 0;
    for i in 0..points.len() {
        if visited[i] {
            continue;
        }
        visited[i] = true;
        let seeds = neighbours(i);
        if seeds.len() < min_points {
            continue;
        }
        let c = clusters;
        clusters += 1;
        labels[i] = Some(c);
        let mut queue = seeds;
        while let Some(j) = queue.pop() {
            if labels[j].is_none() {
                labels[j] = Some(c);
            }
            if !visited[j] {
                visited[j] = true;
                let more = neighbours(j);
                if more.len() >= min_points {
                    queue.extend(more);
                }
            }
        }
    }
    (labels, clusters)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dbscan_separates_clusters_and_noise() {
        let pts = [
            [0.0, 0.0],
            [0.1, 0.0],
            [0.25, 0.0],
            [2.0, 2.0],
            [2.1, 2.05],
            [5.0, 5.0],
        ];
        let (labels, n) = dbscan(&pts, 0.2, 2);
        assert_eq!(n, 2);
        assert_eq!(labels, vec![Some(0), Some(0), Some(0), Some(1), Some(1), None]);
        // With a larger minimum the chain's end points are border points, the isolated one noise.
        let (labels, n) = dbscan(&pts, 0.2, 3);
        assert_eq!(n, 1);
        assert_eq!(labels[..3], [Some(0), Some(0), Some(0)]);
        assert_eq!(labels[3..], [None, None, None]);
    }
}
