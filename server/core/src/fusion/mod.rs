//! Opti-acoustic fusion: one synchronised frame set (horizontal ping, vertical ping,
//! segmentation mask) becomes a [`FusedCloud`] of map-frame points, each tagged with its
//! source and the GP noise variance its confidence implies.
//!
//! Stages, in the order data flows (ALGORITHM.md §2–§8, paper §IV):
//! [`Cfar`] features → stereo matching (`P_ss`, `d_min`; optionally re-observed in recent
//! keyframes, [`ReobservationParams`]) → the ROI test (`Q_ss`) →
//! close-range elevation arcs (`Q_s`) → image expansion (`Q_e`) → [`Confidence`].
//! [`Fuser`] runs them for one rig and one [`FusionParams`] set, in any [`FusionMode`].
//!
//! ```
//! use seamap_core::fusion::{Cfar, CfarParams};
//! let cfar = Cfar::new(CfarParams::default()).unwrap();
//! assert!((cfar.tau() - 2.749).abs() < 1e-3); // SOCA, Ntc = 40, Pfa = 0.1
//! ```

mod camera_view;
mod cfar;
mod confidence;
mod elevation_arc;
mod fused_cloud;
mod fuser;
mod image_expansion;
mod params;
mod reobservation;
mod single_sonar;
mod stereo_match;

pub use cfar::{Cfar, CfarKind, CfarParams, SonarFeature};
pub use confidence::Confidence;
pub use fused_cloud::{FusedCloud, FusedPoint, PointSource, StageCounts};
pub use fuser::{FrameSet, Fuser, FusionError};
pub use params::{ClusterParams, FusionMode, FusionParams};
pub use reobservation::{ReobservationParams, SonarHistory, SonarReturns, SonarView};
pub use stereo_match::{
    MatchTolerance, StereoMatch, StereoMatches, StereoParams, match_stereo, match_stereo_confirmed,
};
