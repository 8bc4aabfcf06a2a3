//! The five methods of the paper's comparison, run over one set of streams.

use std::sync::Arc;
use std::time::Instant;

use crate::error::FieldError;
use crate::eval::{Scores, score_map};
use crate::fusion::{FusedCloud, Fuser, FusionMode, FusionParams};
use crate::mapping::{Backend, OccupancyMap, Scan, new_map};
use crate::sensors::VehicleRig;
use crate::session::VehiclePipeline;
use crate::sim::{Scene, SimMessage};

/// A point-cloud method and a mapping backend (ALGORITHM.md §11).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Stereo sonar + camera, heteroscedastic GP: the paper's method.
    GpcSsRgb,
    /// The same clouds, one noise for every point.
    GpSsRgb,
    /// The same clouds into a log-odds map (OctoMap's model).
    OctoSsRgb,
    /// Horizontal sonar + camera (Collado-Gonzalez et al. 2025), GP.
    GpSRgb,
    /// Stereo sonar only (McConnell 2020), GP.
    GpSs,
}

impl Method {
    /// All five, in the paper's table order.
    pub const ALL: [Method; 5] = [
        Method::GpcSsRgb,
        Method::GpSsRgb,
        Method::OctoSsRgb,
        Method::GpSRgb,
        Method::GpSs,
    ];

    /// File-name slug, e.g. `gpc-ss-rgb`.
    pub fn slug(self) -> &'static str {
        match self {
            Method::GpcSsRgb => "gpc-ss-rgb",
            Method::GpSsRgb => "gp-ss-rgb",
            Method::OctoSsRgb => "octo-ss-rgb",
            Method::GpSRgb => "gp-s-rgb",
            Method::GpSs => "gp-ss",
        }
    }

    /// The method of a slug, e.g. `gpc-ss-rgb`.
    pub fn from_slug(slug: &str) -> Result<Self, FieldError> {
        Self::ALL.into_iter().find(|m| m.slug() == slug).ok_or_else(|| {
            let known: Vec<_> = Self::ALL.iter().map(|m| m.slug()).collect();
            FieldError::new(
                "method",
                "slug",
                format_args!("{slug:?} is none of {}", known.join(", ")),
            )
        })
    }

    /// The paper's name, e.g. `GPC SS RGB`.
    pub fn label(self) -> &'static str {
        match self {
            Method::GpcSsRgb => "GPC SS RGB",
            Method::GpSsRgb => "GP SS RGB",
            Method::OctoSsRgb => "Octo SS RGB",
            Method::GpSRgb => "GP S RGB",
            Method::GpSs => "GP SS",
        }
    }

    /// Which clouds it maps.
    pub fn fusion_mode(self) -> FusionMode {
        match self {
            Method::GpcSsRgb | Method::GpSsRgb | Method::OctoSsRgb => FusionMode::StereoCamera,
            Method::GpSRgb => FusionMode::SingleSonarCamera,
            Method::GpSs => FusionMode::StereoOnly,
        }
    }

    /// Which map it builds.
    pub fn backend(self) -> Backend {
        match self {
            Method::GpcSsRgb => Backend::Gpc,
            Method::OctoSsRgb => Backend::LogOdds,
            Method::GpSsRgb | Method::GpSRgb | Method::GpSs => Backend::Gp,
        }
    }
}

/// One method's run: its keyframes, its map, time per keyframe and scores.
#[derive(Debug)]
pub struct MethodRun {
    /// The method.
    pub method: Method,
    /// The fused keyframes it mapped (shared by the methods of one fusion mode).
    pub keyframes: Arc<[FusedCloud]>,
    /// The map.
    pub map: Box<dyn OccupancyMap>,
    /// Mapping time of each keyframe, milliseconds.
    pub map_ms: Vec<f64>,
    /// The map's scores.
    pub scores: Scores,
}

/// Fuses `messages` once per fusion mode, maps the keyframes with each of `methods` and
/// scores each map against `scene`. `progress(stage, done, total)` follows each stage:
/// fusing a mode's messages, then mapping a method's keyframes.
pub fn run_methods(
    messages: &[SimMessage],
    rig: &VehicleRig,
    scene: &Scene,
    preset: &str,
    methods: &[Method],
    inlier_distance: f64,
    progress: &mut dyn FnMut(&str, usize, usize),
) -> Result<Vec<MethodRun>, FieldError> {
    let base = FusionParams::preset(preset)?;
    let mut clouds: Vec<(FusionMode, Arc<[FusedCloud]>)> = Vec::new();
    let mut runs = Vec::new();
    for &method in methods {
        let mode = method.fusion_mode();
        if !clouds.iter().any(|(m, _)| *m == mode) {
            let fuser = Fuser::new(rig.clone(), FusionParams { mode, ..base })?;
            let mut pipeline = VehiclePipeline::new(Arc::new(fuser));
            let mut keyframes = Vec::new();
            let stage = format!("fusing {} clouds", mode.label());
            for (k, message) in messages.iter().enumerate() {
                if k % 256 == 0 {
                    progress(&stage, k, messages.len());
                }
                let out = pipeline.push(message.clone().into());
                keyframes.extend(out.map_err(|e| FieldError::new("simulated streams", "messages", e))?);
            }
            keyframes.extend(pipeline.finish());
            clouds.push((mode, keyframes.into()));
        }
        let keyframes = clouds
            .iter()
            .find(|(m, _)| *m == mode)
            .map(|(_, k)| Arc::clone(k))
            .expect("fused above");
        let mut map = new_map(method.backend(), preset)?;
        let mut map_ms = Vec::with_capacity(keyframes.len());
        let stage = format!("mapping {}", method.label());
        for (k, cloud) in keyframes.iter().enumerate() {
            progress(&stage, k, keyframes.len());
            let scan = Scan::from(cloud);
            let t0 = Instant::now();
            map.insert(&scan)?;
            map_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let scores = score_map(map.as_ref(), scene, inlier_distance);
        runs.push(MethodRun {
            method,
            keyframes,
            map,
            map_ms,
            scores,
        });
    }
    Ok(runs)
}
