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
