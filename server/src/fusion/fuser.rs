//! One synchronised frame set → one [`FusedCloud`] (the whole of ALGORITHM.md §2–§8).

use crate::error::FieldError;
use crate::fusion::camera_view::{CameraView, PixelSet};
use crate::fusion::elevation_arc::project_arcs;
use crate::fusion::image_expansion::{Expansion, Line, expand};
use crate::fusion::single_sonar::fuse_single_sonar;
use crate::fusion::stereo_match::{MatchTolerance, match_stereo};
use crate::fusion::{
    Cfar, CfarParams, FusedCloud, FusedPoint, FusionMode, FusionParams, PointSource, StageCounts,
};
use crate::geometry::{Point, Transform};
use crate::sensors::{LabelImage, RayTable, SonarPing, VehicleRig};

/// The sensor data of one instant: the horizontal ping, and the vertical ping and the
/// segmentation of the nearest camera frame where there are any.
#[derive(Debug, Clone, Copy)]
pub struct FrameSet<'a> {
    /// The horizontal sonar's ping; its stamp is the frame set's time.
    pub horizontal: &'a SonarPing,
    /// The vertical sonar's ping (required by the stereo modes).
    pub vertical: Option<&'a SonarPing>,
    /// The camera frame's segmentation R, in raw camera pixels.
    pub mask: Option<&'a LabelImage>,
}

/// Why a frame set could not be fused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FusionError {
    /// The mode matches stereo pairs but the frame set has no vertical ping.
    #[error("fusion mode {mode:?} needs a vertical sonar ping, and the frame set has none")]
    MissingVerticalPing {
        /// The session's mode.
        mode: FusionMode,
    },
    /// Both pings have a single range bin and no range tolerance is set, so stereo
    /// association has no bin width.
    #[error("both pings have a single range bin: set fusion parameter `range_tolerance`")]
    NoRangeTolerance,
    /// The mask does not have the camera's size.
    #[error("mask is {got_width} × {got_height} pixels but the rig's camera is {width} × {height}")]
    MaskSize {
        /// Mask width.
        got_width: u32,
        /// Mask height.
        got_height: u32,
        /// Camera width.
        width: u32,
        /// Camera height.
        height: u32,
    },
}

/// Fuses frame sets of one rig with one parameter set. Cheap to share between threads:
/// `fuse` takes `&self`.
#[derive(Debug)]
pub struct Fuser {
    rig: VehicleRig,
    params: FusionParams,
    cfar: Cfar,
    first_return_cfar: Cfar,
    rays: Option<RayTable>,
}

impl Fuser {
    /// Validates the parameters against the rig and prepares every stage (CFAR thresholds,
    /// the camera's undistorted rays).
    /// The camera modes need a rig with a camera.
    pub fn new(rig: VehicleRig, params: FusionParams) -> Result<Self, FieldError> {
        params.validate()?;
        if rig.camera.is_none() && params.mode != FusionMode::StereoOnly {
            return Err(FieldError::new(
                "fusion parameters",
                "mode",
                format_args!(
                    "{:?} needs a camera and rig {:?} has none; use StereoOnly",
                    params.mode, rig.name
                ),
            ));
        }
        let cfar = Cfar::new(params.cfar).map_err(|e| e.within("cfar"))?;
        let first_return_cfar = Cfar::new(CfarParams {
            min_intensity: params.cluster.min_intensity,
            ..params.cfar
        })
        .map_err(|e| e.within("cluster"))?;
        let rays = rig.camera.as_ref().map(|c| RayTable::new(c.model()));
        Ok(Self {
            rig,
            params,
            cfar,
            first_return_cfar,
            rays,
        })
    }

    /// The rig.
    pub fn rig(&self) -> &VehicleRig {
        &self.rig
    }

    /// The parameters.
    pub fn params(&self) -> &FusionParams {
        &self.params
    }

    /// Fuses one frame set seen from vehicle pose `t_map_vehicle`.
    pub fn fuse(&self, frames: &FrameSet, t_map_vehicle: &Transform) -> Result<FusedCloud, FusionError> {
        // The mask is checked in every mode; the stereo-only mode then ignores it.
        let view = self
            .camera_view(frames.mask)?
            .filter(|_| self.params.mode != FusionMode::StereoOnly);
        let sonar_only = view.is_none();
        let mut counts = StageCounts::default();
        let mut points: Vec<(Point, PointSource)> = Vec::new();
        match self.params.mode {
            FusionMode::StereoCamera | FusionMode::StereoOnly => {
                let vertical = frames.vertical.ok_or(FusionError::MissingVerticalPing {
                    mode: self.params.mode,
                })?;
                // Association window: the coarser of the two pings' range resolutions.
                let (h, v) = (frames.horizontal, vertical);
                let tolerance = MatchTolerance {
                    range: (self.params.range_tolerance)
                        .unwrap_or_else(|| h.range_resolution().max(v.range_resolution())),
                    bearing: h.bearing_resolution().max(v.bearing_resolution()),
                };
                if tolerance.range <= 0.0 {
                    return Err(FusionError::NoRangeTolerance);
                }
                self.fuse_stereo(
                    frames.horizontal,
                    vertical,
                    tolerance,
                    view.as_ref(),
                    &mut counts,
                    &mut points,
                );
            }
            FusionMode::SingleSonarCamera => {
                let returns = self.first_return_cfar.detect_first_per_beam(frames.horizontal);
                counts.features_horizontal = returns.len();
                if let Some(view) = &view {
                    let (expanded, clusters) = fuse_single_sonar(
                        &returns,
                        &self.rig.horizontal,
                        view,
                        &self.params.cluster,
                        self.params.elevation_samples,
                    );
                    counts.clusters = clusters;
                    counts.q_e = expanded.len();
                    points.extend(expanded.into_iter().map(|p| (p, PointSource::ImageExpansion)));
                }
            }
        }
        let confidence = self.params.confidence;
        let cloud = FusedCloud {
            stamp: frames.horizontal.stamp(),
            origin: t_map_vehicle * Point::from(self.rig.horizontal.t_vehicle_sonar().translation.vector),
            points: points
                .into_iter()
                .map(|(p, source)| FusedPoint {
                    position: t_map_vehicle * p,
                    source,
                    noise_var: confidence.noise_var(source),
                })
                .collect(),
            counts,
            sonar_only,
        };
        tracing::debug!(
            stamp = cloud.stamp,
            features_h = counts.features_horizontal,
            features_v = counts.features_vertical,
            pairs = counts.pairs,
            matches = counts.matches,
            dropped = counts.dropped_inconsistent,
            ghosts = counts.ghosts_dropped,
            close_h = counts.close_horizontal,
            close_v = counts.close_vertical,
            q_ss = counts.q_ss,
            q_s = counts.q_s,
            q_e = counts.q_e,
            sonar_only,
            "fused frame set"
        );
        Ok(cloud)
    }

    /// The camera view of a frame, when there is a camera and a non-empty mask.
    fn camera_view<'a>(
        &'a self,
        mask: Option<&'a LabelImage>,
    ) -> Result<Option<CameraView<'a>>, FusionError> {
        let (Some(mask), Some(camera), Some(rays)) = (mask, &self.rig.camera, &self.rays) else {
            return Ok(None);
        };
        if (mask.width(), mask.height()) != (camera.model().width(), camera.model().height()) {
            return Err(FusionError::MaskSize {
                got_width: mask.width(),
                got_height: mask.height(),
                width: camera.model().width(),
                height: camera.model().height(),
            });
        }
        Ok(mask.has_regions().then(|| CameraView::new(camera, rays, mask)))
    }

    /// §2–§7: CFAR, stereo matching, Q_ss; with an ROI also Q_s and Q_e.
    fn fuse_stereo(
        &self,
        h_ping: &SonarPing,
        v_ping: &SonarPing,
        tolerance: MatchTolerance,
        view: Option<&CameraView>,
        counts: &mut StageCounts,
        out: &mut Vec<(Point, PointSource)>,
    ) {
        let (rig, params) = (&self.rig, &self.params);
        let f_h = self.cfar.detect(h_ping);
        let f_v = self.cfar.detect(v_ping);
        counts.features_horizontal = f_h.len();
        counts.features_vertical = f_v.len();
        let stereo = match_stereo(
            &f_h,
            &f_v,
            &rig.horizontal,
            &rig.vertical,
            tolerance,
            &params.stereo,
        );
        counts.pairs = stereo.pairs;
        counts.matches = stereo.matches.len();
        counts.dropped_inconsistent = stereo.dropped;

        let Some(view) = view else {
            // §5: no ROI, so Q_ss = P_ss and mapping goes on with sonar alone.
            counts.q_ss = stereo.matches.len();
            out.extend(stereo.matches.iter().map(|m| (m.point, PointSource::StereoSonar)));
            return;
        };
        // §5: Q_ss keeps the matches that project into R.
        let t_camera_vehicle = view.camera_from(&Transform::identity());
        for m in &stereo.matches {
            if view
                .hit(&t_camera_vehicle.apply(&m.point))
                .is_some_and(|h| h.label != 0)
            {
                out.push((m.point, PointSource::StereoSonar));
                counts.q_ss += 1;
            }
        }
        counts.ghosts_dropped = stereo.matches.len() - counts.q_ss;

        // §6: close-range features (over all features of each sonar) swept into the image.
        let close = |f: &[crate::fusion::SonarFeature]| {
            f.iter()
                .filter(|x| x.range < stereo.d_min)
                .copied()
                .collect::<Vec<_>>()
        };
        let (c_h, c_v) = (close(&f_h), close(&f_v));
        counts.close_horizontal = c_h.len();
        counts.close_vertical = c_v.len();
        let arcs_h = project_arcs(&c_h, &rig.horizontal, view, params.elevation_samples);
        let arcs_v = project_arcs(&c_v, &rig.vertical, view, params.elevation_samples);
        counts.q_s = arcs_h.inside.len() + arcs_v.inside.len();
        out.extend(
            arcs_h
                .inside
                .iter()
                .chain(&arcs_v.inside)
                .map(|s| (s.point, PointSource::ElevationArc)),
        );

        // §7: expansion along columns (horizontal sonar) and, per instance, rows (vertical).
        let mask = view.mask();
        let mut taken = PixelSet::new(mask.width(), mask.height());
        let along_columns = Expansion {
            line: Line::Column,
            per_instance: false,
            exclude: Some(&arcs_h.prior),
        };
        let along_rows = Expansion {
            line: Line::Row,
            per_instance: true,
            exclude: Some(&arcs_v.prior),
        };
        let expanded_h = expand(&arcs_h.inside, along_columns, view, &mut taken);
        let expanded_v = expand(&arcs_v.inside, along_rows, view, &mut taken);
        counts.q_e = expanded_h.len() + expanded_v.len();
        out.extend(
            expanded_h
                .into_iter()
                .chain(expanded_v)
                .map(|p| (p, PointSource::ImageExpansion)),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::Confidence;
    use crate::geometry::transform_from_xyz_rpy;
    use crate::sim::{PingFormat, Scene, SceneObject, SimRng, SonarNoise, render_mask, render_ping};

    struct Frame {
        h: SonarPing,
        v: SonarPing,
        mask: LabelImage,
    }

    fn rig() -> VehicleRig {
        crate::sim::tank_rig()
    }

    fn render(scene: &Scene, pose: &Transform, seed: u64) -> Frame {
        let rig = rig();
        let mut rng = SimRng::new(seed);
        let (format, noise) = (PingFormat::default(), SonarNoise::default());
        let camera = rig.camera.as_ref().unwrap();
        Frame {
            h: render_ping(scene, &rig.horizontal, pose, 0.0, format, noise, &mut rng).unwrap(),
            v: render_ping(scene, &rig.vertical, pose, 0.0, format, noise, &mut rng).unwrap(),
            mask: render_mask(scene, camera, &RayTable::new(camera.model()), pose),
        }
    }

    fn fuse(mode: FusionMode, frame: &Frame, mask: Option<&LabelImage>, pose: &Transform) -> FusedCloud {
        let fuser = Fuser::new(
            rig(),
            FusionParams {
                mode,
                ..FusionParams::tank()
            },
        )
        .unwrap();
        fuser
            .fuse(
                &FrameSet {
                    horizontal: &frame.h,
                    vertical: Some(&frame.v),
                    mask,
                },
                pose,
            )
            .unwrap()
    }

    /// Sorted distances of a source's points to the scene's surfaces.
    fn errors(scene: &Scene, cloud: &FusedCloud, source: PointSource) -> Vec<f64> {
        let mut e: Vec<f64> = cloud
            .points_from(source)
            .map(|p| scene.distance_to_surface(&p.position))
            .collect();
        e.sort_by(f64::total_cmp);
        e
    }

    fn quantile(sorted: &[f64], q: f64) -> f64 {
        sorted[((sorted.len() - 1) as f64 * q).round() as usize]
    }

    #[test]
    fn stereo_points_lie_on_the_targets_and_the_mask_drops_ghosts() {
        let scene = Scene::demo();
        let pose = Transform::identity();
        let frame = render(&scene, &pose, 3);
        let with_mask = fuse(FusionMode::StereoCamera, &frame, Some(&frame.mask), &pose);
        let c = with_mask.counts;
        assert!(!with_mask.sonar_only);
        assert!(c.q_ss >= 20, "{c:?}");
        assert_eq!(c.q_ss + c.ghosts_dropped, c.matches);
        assert_eq!(c.matches + c.dropped_inconsistent, c.pairs);
        let e = errors(&scene, &with_mask, PointSource::StereoSonar);
        assert!(
            quantile(&e, 0.5) < 0.01 && quantile(&e, 0.9) < 0.03,
            "median {} p90 {}",
            quantile(&e, 0.5),
            quantile(&e, 0.9)
        );

        // Without a mask every match is kept (sonar-only fallback), ghosts included.
        let without = fuse(FusionMode::StereoCamera, &frame, None, &pose);
        assert!(without.sonar_only);
        assert_eq!(without.counts.q_ss, without.counts.matches);
        assert_eq!((without.counts.q_s, without.counts.q_e), (0, 0));
        assert!(c.ghosts_dropped > 0, "{c:?}");
        let e_all = errors(&scene, &without, PointSource::StereoSonar);
        assert!(
            quantile(&e_all, 0.9) > quantile(&e, 0.9),
            "the mask removes the worst points"
        );
    }

    #[test]
    fn close_targets_give_arc_and_expansion_points_near_their_surface() {
        // A ball nearer than every stereo match and outside the vertical sonar's fan
        // (25° to the side): only its arc, through the camera, can place it.
        let mut scene = Scene::demo();
        scene.objects.push(SceneObject::sphere(
            crate::geometry::Point::new(0.9, 0.42, -0.05),
            0.1,
            0.9,
            4,
        ));
        let pose = Transform::identity();
        let frame = render(&scene, &pose, 5);
        let cloud = fuse(FusionMode::StereoCamera, &frame, Some(&frame.mask), &pose);
        let c = cloud.counts;
        assert!(c.close_horizontal > 0 && c.q_s > 0 && c.q_e > 0, "{c:?}");
        let arcs = errors(&scene, &cloud, PointSource::ElevationArc);
        let expanded = errors(&scene, &cloud, PointSource::ImageExpansion);
        assert!(quantile(&arcs, 0.5) < 0.03, "arc median {}", quantile(&arcs, 0.5));
        assert!(
            quantile(&expanded, 0.5) < 0.08,
            "expansion median {}",
            quantile(&expanded, 0.5)
        );
        // Each source carries its own noise (§8).
        for p in &cloud.points {
            assert_eq!(p.noise_var, Confidence::TANK.noise_var(p.source));
        }
        // At most one expansion point per pixel: no two expansion points coincide.
        let mut seen = std::collections::HashSet::new();
        for p in cloud.points_from(PointSource::ImageExpansion) {
            assert!(seen.insert(p.position.coords.map(|x| (x * 1e6).round() as i64)));
        }
    }

    #[test]
    fn an_empty_mask_means_sonar_alone() {
        let scene = Scene::demo();
        let pose = Transform::identity();
        let frame = render(&scene, &pose, 3);
        let empty = LabelImage::empty(960, 540).unwrap();
        let cloud = fuse(FusionMode::StereoCamera, &frame, Some(&empty), &pose);
        assert!(cloud.sonar_only);
        assert_eq!(cloud.counts.q_ss, cloud.counts.matches);
        assert!(cloud.points.iter().all(|p| p.source == PointSource::StereoSonar));
    }

    #[test]
    fn points_and_origin_are_in_the_map_frame() {
        let scene = Scene::demo();
        let pose = transform_from_xyz_rpy([1.0, -2.0, 0.5], [0.0, 0.0, 0.3]);
        // Move the scene with the vehicle: the same data, seen from elsewhere.
        let moved = Scene {
            objects: scene
                .objects
                .iter()
                .map(|o| SceneObject {
                    pose: pose * o.pose,
                    ..o.clone()
                })
                .collect(),
            ..scene.clone()
        };
        let frame = render(&moved, &pose, 3);
        let here = fuse(
            FusionMode::StereoCamera,
            &render(&scene, &Transform::identity(), 3),
            None,
            &Transform::identity(),
        );
        let there = fuse(FusionMode::StereoCamera, &frame, None, &pose);
        assert_eq!(here.points.len(), there.points.len());
        for (a, b) in here.points.iter().zip(&there.points) {
            assert!((pose * a.position - b.position).norm() < 1e-9);
        }
        assert!((there.origin - crate::geometry::Point::new(1.0, -2.0, 0.5)).norm() < 1e-12);
    }

    #[test]
    fn the_baseline_modes() {
        let scene = Scene::demo();
        let pose = Transform::identity();
        let frame = render(&scene, &pose, 3);
        let stereo_only = fuse(FusionMode::StereoOnly, &frame, Some(&frame.mask), &pose);
        assert!(stereo_only.sonar_only);
        assert_eq!(stereo_only.counts.q_ss, stereo_only.counts.matches);

        let single = fuse(FusionMode::SingleSonarCamera, &frame, Some(&frame.mask), &pose);
        assert!(
            single.counts.clusters >= 2 && single.counts.q_e > 0,
            "{:?}",
            single.counts
        );
        assert!(
            single
                .points
                .iter()
                .all(|p| p.source == PointSource::ImageExpansion)
        );
        let e = errors(&scene, &single, PointSource::ImageExpansion);
        assert!(
            quantile(&e, 0.5) < 0.08,
            "single-sonar median {}",
            quantile(&e, 0.5)
        );
        assert!(
            fuse(FusionMode::SingleSonarCamera, &frame, None, &pose)
                .points
                .is_empty()
        );
    }

    #[test]
    fn bad_frame_sets_are_refused() {
        let scene = Scene::demo();
        let frame = render(&scene, &Transform::identity(), 3);
        let fuser = Fuser::new(rig(), FusionParams::tank()).unwrap();
        let blind = VehicleRig {
            camera: None,
            ..rig()
        };
        assert_eq!(
            Fuser::new(blind.clone(), FusionParams::tank()).unwrap_err().field,
            "mode"
        );
        let stereo_only = FusionParams {
            mode: FusionMode::StereoOnly,
            ..FusionParams::tank()
        };
        assert!(Fuser::new(blind, stereo_only).is_ok());
        let no_vertical = FrameSet {
            horizontal: &frame.h,
            vertical: None,
            mask: None,
        };
        assert_eq!(
            fuser.fuse(&no_vertical, &Transform::identity()),
            Err(FusionError::MissingVerticalPing {
                mode: FusionMode::StereoCamera
            })
        );
        let small = LabelImage::empty(640, 480).unwrap();
        let wrong = FrameSet {
            horizontal: &frame.h,
            vertical: Some(&frame.v),
            mask: Some(&small),
        };
        assert!(matches!(
            fuser.fuse(&wrong, &Transform::identity()),
            Err(FusionError::MaskSize { got_width: 640, .. })
        ));
        let one_bin = |t: f64| {
            SonarPing::new(
                t,
                1,
                1,
                vec![0.0],
                crate::sensors::RangeAxis::Explicit(vec![1.0]),
                crate::sensors::Samples::U8(vec![200]),
            )
            .unwrap()
        };
        let (h1, v1) = (one_bin(0.0), one_bin(0.0));
        let single_bin = FrameSet {
            horizontal: &h1,
            vertical: Some(&v1),
            mask: None,
        };
        assert_eq!(
            fuser.fuse(&single_bin, &Transform::identity()),
            Err(FusionError::NoRangeTolerance)
        );
        let bad = FusionParams {
            elevation_samples: 1,
            ..FusionParams::tank()
        };
        assert_eq!(Fuser::new(rig(), bad).unwrap_err().field, "elevation_samples");
    }
}
