//! One synchronised frame set → one [`FusedCloud`] (the whole of ALGORITHM.md §2–§8).

use crate::error::FieldError;
use crate::fusion::camera_view::{CameraView, PixelSet};
use crate::fusion::elevation_arc::project_arcs;
use crate::fusion::image_expansion::{Expansion, Line, expand};
use crate::fusion::reobservation::Reobservation;
use crate::fusion::single_sonar::fuse_single_sonar;
use crate::fusion::stereo_match::{MatchTolerance, match_stereo_confirmed};
use crate::fusion::{
    Cfar, CfarParams, FusedCloud, FusedPoint, FusionMode, FusionParams, PointSource, SonarHistory,
    SonarReturns, SonarView, StageCounts,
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

    /// Fuses one frame set seen from vehicle pose `t_map_vehicle`, on its own: with
    /// re-observation on, there is no earlier keyframe to check its stereo points against.
    pub fn fuse(&self, frames: &FrameSet, t_map_vehicle: &Transform) -> Result<FusedCloud, FusionError> {
        self.fuse_after(frames, t_map_vehicle, &mut SonarHistory::new())
    }

    /// Fuses one frame set as the next keyframe of the vehicle whose recent keyframes
    /// `history` holds: with re-observation on (`FusionParams::reobservation`), stereo
    /// points those keyframes do not see again are dropped, and this keyframe's returns
    /// join the history. Without it the history is left alone.
    pub fn fuse_after(
        &self,
        frames: &FrameSet,
        t_map_vehicle: &Transform,
        history: &mut SonarHistory,
    ) -> Result<FusedCloud, FusionError> {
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
                    (frames.horizontal, vertical),
                    tolerance,
                    view.as_ref(),
                    (t_map_vehicle, history),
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
            vehicle_pose: *t_map_vehicle,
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
            unconfirmed = counts.unconfirmed,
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
        (h_ping, v_ping): (&SonarPing, &SonarPing),
        tolerance: MatchTolerance,
        view: Option<&CameraView>,
        (t_map_vehicle, history): (&Transform, &mut SonarHistory),
        counts: &mut StageCounts,
        out: &mut Vec<(Point, PointSource)>,
    ) {
        let (rig, params) = (&self.rig, &self.params);
        let f_h = self.cfar.detect(h_ping);
        let f_v = self.cfar.detect(v_ping);
        counts.features_horizontal = f_h.len();
        counts.features_vertical = f_v.len();
        let mounts = (&rig.horizontal, &rig.vertical);
        let test = params
            .reobservation
            .filter(|_| !history.is_empty())
            .map(|r| Reobservation::new(history, mounts, t_map_vehicle, tolerance, r));
        let stereo = match_stereo_confirmed((&f_h, &f_v), mounts, tolerance, &params.stereo, |p| {
            test.as_ref().is_none_or(|t| t.confirms(p))
        });
        if let Some(reobservation) = params.reobservation {
            history.push(
                SonarView {
                    t_map_vehicle: *t_map_vehicle,
                    horizontal: SonarReturns::new(&f_h),
                    vertical: SonarReturns::new(&f_v),
                },
                reobservation.keyframes,
            );
        }
        counts.pairs = stereo.pairs;
        counts.unconfirmed = stereo.unconfirmed;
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
