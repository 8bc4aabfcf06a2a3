//! The output of fusing one synchronised frame set.

use crate::geometry::{Point, Transform};

/// Which step of the method produced a point; it decides the point's confidence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PointSource {
    /// Q_ss: a stereo-sonar match (inside the ROI when there is one).
    StereoSonar,
    /// Q_s: a close-range feature's elevation arc sample that fell inside the ROI.
    ElevationArc,
    /// Q_e: an ROI pixel given a depth by image expansion.
    ImageExpansion,
}

/// One fused point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedPoint {
    /// Position, map frame, metres.
    pub position: Point,
    /// Where it came from.
    pub source: PointSource,
    /// GP noise variance σ²_n = 1/α of its source.
    pub noise_var: f64,
}

/// How many items each stage saw or produced (logged for every frame set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StageCounts {
    /// CFAR features of the horizontal ping.
    pub features_horizontal: usize,
    /// CFAR features of the vertical ping.
    pub features_vertical: usize,
    /// Range-bin pairs formed by stereo matching.
    pub pairs: usize,
    /// Pairs kept after refinement (P_ss).
    pub matches: usize,
    /// Pairs dropped by the residual or fan check.
    pub dropped_inconsistent: usize,
    /// P_ss points removed because they fell outside the ROI (ghosts).
    pub ghosts_dropped: usize,
    /// Pairs dropped because recent keyframes did not see them again (ghosts; with
    /// `FusionParams::reobservation` only).
    pub unconfirmed: usize,
    /// Close-range horizontal features (C_h).
    pub close_horizontal: usize,
    /// Close-range vertical features (C_v).
    pub close_vertical: usize,
    /// Clusters of returns (single-sonar mode only).
    pub clusters: usize,
    /// Size of Q_ss.
    pub q_ss: usize,
    /// Size of Q_s.
    pub q_s: usize,
    /// Size of Q_e.
    pub q_e: usize,
}

/// Map-frame points of one frame set with their sources and noise, and the sensor origin
/// the mapper casts free-space rays from.
#[derive(Debug, Clone, PartialEq)]
pub struct FusedCloud {
    /// Time of the frame set (the horizontal ping's stamp), seconds.
    pub stamp: f64,
    /// The horizontal sonar's position, map frame, metres.
    pub origin: Point,
    /// The vehicle's pose at `stamp`, `T_map_vehicle`.
    pub vehicle_pose: Transform,
    /// The points.
    pub points: Vec<FusedPoint>,
    /// What each stage did.
    pub counts: StageCounts,
    /// True when no ROI was available and mapping went on with sonar alone.
    pub sonar_only: bool,
}

impl From<&FusedCloud> for crate::mapping::Scan {
    fn from(cloud: &FusedCloud) -> Self {
        Self {
            origin: cloud.origin,
            points: cloud
                .points
                .iter()
                .map(|p| crate::mapping::ScanPoint {
                    position: p.position,
                    noise_var: p.noise_var,
                })
                .collect(),
        }
    }
}

impl FusedCloud {
    /// The points of one source.
    pub fn points_from(&self, source: PointSource) -> impl Iterator<Item = &FusedPoint> {
        self.points.iter().filter(move |p| p.source == source)
    }
}
