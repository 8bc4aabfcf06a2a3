//! The paper's five methods (ALGORITHM.md §11): which point clouds are fused, and which map
//! they go into. A session is mapped by one; the evaluation compares all five.

use crate::error::FieldError;
use crate::fusion::FusionMode;
use crate::mapping::Backend;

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
