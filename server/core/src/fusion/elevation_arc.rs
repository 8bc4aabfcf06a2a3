//! Q_s: close-range features swept across their elevation arc into the image
//! (paper §IV-E, ALGORITHM.md §6).
//!
//! A feature `(r, θ)` could lie anywhere on the arc `r (cos φ cos θ, cos φ sin θ, sin φ)`,
//! `φ ∈ [−a/2, a/2]`. Its samples are projected into the image; those landing inside the
//! ROI are kept. Every projected pixel, inside the ROI or not, is a "prior" pixel of its
//! sonar, which image expansion (§7) must not fill again.

use crate::fusion::SonarFeature;
use crate::fusion::camera_view::{CameraView, PixelHit, PixelSet};
use crate::geometry::Point;
use crate::sensors::SonarMount;

/// An arc sample that fell inside the ROI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ArcSample {
    /// The sample, vehicle frame.
    pub point: Point,
    /// Where it landed.
    pub hit: PixelHit,
    /// Index of its feature in the list given.
    pub feature: usize,
}

/// The arcs of one sonar's features.
#[derive(Debug)]
pub(crate) struct ArcProjection {
    /// Samples inside the ROI (Q_s of this sonar).
    pub inside: Vec<ArcSample>,
    /// Every pixel any sample projected to.
    pub prior: PixelSet,
}

/// The elevation angles of `n ≥ 2` samples spread evenly over the aperture, ends included.
pub(crate) fn elevation_samples(mount: &SonarMount, n: usize) -> Vec<(f64, f64)> {
    let half = 0.5 * mount.vertical_aperture();
    (0..n)
        .map(|i| (-half + 2.0 * half * i as f64 / (n - 1) as f64).sin_cos())
        .collect()
}

/// Sweeps each feature over the sonar's elevation aperture into the camera.
pub(crate) fn project_arcs(
    features: &[SonarFeature],
    mount: &SonarMount,
    view: &CameraView,
    samples: usize,
) -> ArcProjection {
    let mask = view.mask();
    let mut prior = PixelSet::new(mask.width(), mask.height());
    let mut inside = Vec::new();
    let t_vehicle_sonar = crate::fusion::camera_view::FastTransform::new(mount.t_vehicle_sonar());
    let t_camera_sonar = view.camera_from(mount.t_vehicle_sonar());
    let phis = elevation_samples(mount, samples);
    for (k, f) in features.iter().enumerate() {
        let (sin_t, cos_t) = f.bearing.sin_cos();
        for &(sin_p, cos_p) in &phis {
            let p_sonar = Point::new(f.range * cos_p * cos_t, f.range * cos_p * sin_t, f.range * sin_p);
            let Some(hit) = view.hit(&t_camera_sonar.apply(&p_sonar)) else {
                continue;
            };
            prior.insert(hit.pixel);
            if hit.label != 0 {
                inside.push(ArcSample {
                    point: t_vehicle_sonar.apply(&p_sonar),
                    hit,
                    feature: k,
                });
            }
        }
    }
    ArcProjection { inside, prior }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::{LabelImage, RayTable};

    /// The arc of a horizontal feature 2 m straight ahead, 100 samples, over `mask`.
    fn arcs_of_a_feature_ahead(mask: LabelImage) -> ArcProjection {
        let rig = crate::preset::tank_rig();
        let camera = rig.camera.as_ref().unwrap();
        let rays = RayTable::new(camera.model());
        let view = CameraView::new(camera, &rays, &mask);
        let feature = SonarFeature {
            range: 2.0,
            bearing: 0.0,
            intensity: 100.0,
            range_bin: 0,
            beam: 0,
        };
        project_arcs(&[feature], &rig.horizontal, &view, 100)
    }

    #[test]
    fn a_horizontal_feature_ahead_sweeps_a_vertical_line_over_the_aperture() {
        // Everything is region 1, so every sample that lands in the image is kept.
        let arcs = arcs_of_a_feature_ahead(LabelImage::new(960, 540, vec![1; 960 * 540]).unwrap());
        assert_eq!(arcs.inside.len(), 100);
        // Every sample is at the feature's range from the sonar and on its bearing.
        for s in &arcs.inside {
            assert!((s.point.coords.norm() - 2.0).abs() < 1e-12);
            assert!(s.point.y.abs() < 1e-12);
        }
        // Ends of the arc: ±10° elevation, 2 m out.
        let (lo, hi) = (arcs.inside[0].point, arcs.inside[99].point);
        assert!((lo.z + 2.0 * 10f64.to_radians().sin()).abs() < 1e-12);
        assert!((hi.z - 2.0 * 10f64.to_radians().sin()).abs() < 1e-12);
        // The camera is 15 cm to the side: the line is a column offset from the centre,
        // nearly vertical (distortion bends it by a pixel or two), spanning ±0.35 m of height.
        let cols: Vec<u32> = arcs.inside.iter().map(|s| s.hit.pixel.col).collect();
        let (cmin, cmax) = (*cols.iter().min().unwrap(), *cols.iter().max().unwrap());
        assert!(cmax - cmin <= 3, "columns {cmin}..{cmax}");
        let expected_col = 480.0 - 560.0 * 0.15 / 2.0;
        assert!(
            (f64::from(cmin) - expected_col).abs() < 4.0,
            "column {cmin}, expected ≈ {expected_col}"
        );
        let rows: Vec<u32> = arcs.inside.iter().map(|s| s.hit.pixel.row).collect();
        let span = f64::from(rows.iter().max().unwrap() - rows.iter().min().unwrap());
        let expected_span = 560.0 * 2.0 * (2.0 * 10f64.to_radians().sin()) / 2.0;
        assert!(
            (span - expected_span).abs() < 0.06 * expected_span,
            "span {span}, expected ≈ {expected_span}"
        );
        // Depths are camera z, about 2 m.
        assert!(arcs.inside.iter().all(|s| (s.hit.depth - 2.0).abs() < 0.05));
    }

    #[test]
    fn samples_outside_the_region_are_prior_pixels_only() {
        // Region: the lower half of the image only.
        let labels = (0..540u32)
            .flat_map(|row| std::iter::repeat_n(u16::from(row >= 270), 960))
            .collect();
        let arcs = arcs_of_a_feature_ahead(LabelImage::new(960, 540, labels).unwrap());
        // The camera sits 15 cm below the sonar: 28 % of the arc (z < −15 cm) is below its centre row.
        assert!(
            arcs.inside.len() > 20 && arcs.inside.len() < 40,
            "{}",
            arcs.inside.len()
        );
        assert!(
            arcs.inside
                .iter()
                .all(|s| s.hit.pixel.row >= 270 && s.hit.label == 1)
        );
        let col = arcs.inside[0].hit.pixel.col;
        let priors_above = (col - 3..=col + 3)
            .flat_map(|col| (0..270).map(move |row| crate::sensors::Pixel { col, row }))
            .filter(|&px| arcs.prior.contains(px))
            .count();
        assert!(
            priors_above > 10,
            "samples above the region still mark prior pixels"
        );
    }
}
