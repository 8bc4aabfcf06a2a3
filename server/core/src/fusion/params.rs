//! Fusion settings: which method runs, and the parameters of each stage.

use crate::error::{FieldError, positive};
use crate::fusion::{CfarParams, Confidence, ReobservationParams, StereoParams};
use crate::preset::Environment;

/// Which of the paper's point-cloud methods (ALGORITHM.md §11) a session runs. The
/// mapping backend (GPC, GP, log-odds) is chosen separately.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FusionMode {
    /// Stereo sonar and camera: Q_ss, Q_s, Q_e (the paper's method, "SS RGB").
    #[default]
    StereoCamera,
    /// Horizontal sonar and camera only ("GP S RGB", Collado-Gonzalez et al. 2025).
    SingleSonarCamera,
    /// Stereo sonar only, no camera ("GP SS", McConnell 2020).
    StereoOnly,
}

impl FusionMode {
    /// The paper's name for its clouds: `SS RGB`, `S RGB` or `SS`.
    pub fn label(self) -> &'static str {
        match self {
            FusionMode::StereoCamera => "SS RGB",
            FusionMode::SingleSonarCamera => "S RGB",
            FusionMode::StereoOnly => "SS",
        }
    }
}

/// Settings of the single-sonar method's clustering of first returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterParams {
    /// Neighbourhood radius in the sonar plane, metres (0.2).
    pub radius: f64,
    /// Smallest cluster, points (2).
    pub min_points: usize,
    /// Intensity gate of its first-return CFAR, sample units (65).
    pub min_intensity: f32,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self {
            radius: 0.2,
            min_points: 2,
            min_intensity: 65.0,
        }
    }
}

/// Everything the fuser needs besides the rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// Which method.
    pub mode: FusionMode,
    /// Feature extraction.
    pub cfar: CfarParams,
    /// Stereo matching.
    pub stereo: StereoParams,
    /// Width of the range bins used for association, metres; `None` takes the coarser of
    /// the two pings' range resolutions.
    pub range_tolerance: Option<f64>,
    /// Elevation samples per close-range feature across the aperture (100).
    pub elevation_samples: usize,
    /// Confidence per source.
    pub confidence: Confidence,
    /// Single-sonar clustering.
    pub cluster: ClusterParams,
    /// Ghost rejection: stereo points must be seen again by recent keyframes (beyond the
    /// paper; `None`, the paper's method, keeps every consistent pair).
    pub reobservation: Option<ReobservationParams>,
}

impl FusionParams {
    /// The paper's tank parameters.
    pub fn tank() -> Self {
        Self {
            mode: FusionMode::StereoCamera,
            cfar: CfarParams::default(),
            stereo: StereoParams::default(),
            range_tolerance: None,
            elevation_samples: 100,
            confidence: Confidence::TANK,
            cluster: ClusterParams::default(),
            reobservation: None,
        }
    }

    /// The paper's marina parameters.
    pub fn marina() -> Self {
        Self {
            confidence: Confidence::MARINA,
            ..Self::tank()
        }
    }

    /// A named preset: "tank" or "marina".
    pub fn preset(name: &str) -> Result<Self, FieldError> {
        Ok(match Environment::parse("fusion parameters", name)? {
            Environment::Tank => Self::tank(),
            Environment::Marina => Self::marina(),
        })
    }

    /// Checks the values that no stage constructor checks itself.
    pub fn validate(&self) -> Result<(), FieldError> {
        const WHAT: &str = "fusion parameters";
        if let Some(t) = self.range_tolerance {
            positive(WHAT, "range_tolerance", t)?;
        }
        if !(2..=10_000).contains(&self.elevation_samples) {
            return Err(FieldError::new(
                WHAT,
                "elevation_samples",
                format_args!("must be in 2..=10000, got {}", self.elevation_samples),
            ));
        }
        if self.stereo.refine_iterations > 20 {
            return Err(FieldError::new(
                WHAT,
                "stereo.refine_iterations",
                "must be at most 20",
            ));
        }
        positive(
            WHAT,
            "stereo.max_residual_factor",
            self.stereo.max_residual_factor,
        )?;
        positive(WHAT, "cluster.radius", self.cluster.radius)?;
        if self.cluster.min_points == 0 {
            return Err(FieldError::new(WHAT, "cluster.min_points", "must be at least 1"));
        }
        if let Some(r) = &self.reobservation {
            r.validate().map_err(|e| e.within("reobservation"))?;
        }
        self.confidence.validate().map_err(|e| e.within("confidence"))
    }
}
