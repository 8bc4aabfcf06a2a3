//! One vehicle's path from raw streams to keyframe clouds: synchronise, look up the pose,
//! gate keyframes, fuse.

use std::collections::VecDeque;
use std::sync::Arc;

use crate::error::FieldError;
use crate::fusion::{FrameSet, FusedCloud, Fuser, FusionMode, SonarHistory};
use crate::geometry::Transform;
use crate::sensors::{CameraFrame, SensorData, SonarPing, SonarRole};
use crate::vehicle::{
    Companion, KeyframeGate, PipelineState, PoseError, PoseTrack, StreamError, SyncLimits, SyncedSet,
    Synchroniser,
};

/// The reference's synchroniser slop, seconds.
pub const SYNC_SLOP: f64 = 0.35;
/// How far from a pose sample a ping may be, seconds.
pub const MAX_POSE_DISTANCE: f64 = 0.5;
/// How much pose history is kept behind the newest pose, seconds.
pub const POSE_RETENTION: f64 = 10.0;

/// A message the pipeline refused; nothing accepted before it is affected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IngestError {
    /// A sensor stream went back in time.
    #[error(transparent)]
    Stream(#[from] StreamError),
    /// A pose was refused.
    #[error(transparent)]
    Pose(#[from] PoseError),
    /// The camera frame's mask does not have the rig camera's size.
    #[error("camera frame mask is {got_width} × {got_height} pixels, the rig's camera is {width} × {height}")]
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
    /// The rig has no camera, so camera frames cannot be used.
    #[error("the rig has no camera; camera frames are refused")]
    NoCamera,
    /// A value failed validation.
    #[error(transparent)]
    Invalid(#[from] FieldError),
}

/// What happened to the frame sets so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PipelineStats {
    /// Frame sets formed by the synchroniser.
    pub frame_sets: u64,
    /// Frame sets that became keyframes and were fused.
    pub keyframes: u64,
    /// Frame sets the keyframe gate turned away.
    pub not_keyframes: u64,
    /// Frame sets without a pose within the limit.
    pub without_pose: u64,
    /// Horizontal pings without a vertical partner (stereo modes).
    pub unpaired: u64,
    /// Messages the synchroniser dropped because its buffers were full.
    pub sync_overflowed: u64,
    /// Frame sets the fuser refused (e.g. single-bin pings without a range tolerance).
    pub fusion_failures: u64,
    /// Keyframes fused with sonar alone because no camera region was available.
    pub sonar_only_keyframes: u64,
    /// Camera frames that came without a segmentation and so could not be used.
    pub frames_without_mask: u64,
}

/// One vehicle's stream state. Push messages in any interleaving (each stream in time
/// order); keyframe clouds come out as soon as their inputs are final.
#[derive(Debug)]
pub struct VehiclePipeline {
    fuser: Arc<Fuser>,
    sync: Synchroniser,
    poses: PoseTrack,
    gate: KeyframeGate,
    waiting: VecDeque<SyncedSet>,
    /// Recent keyframes' returns, for the fuser's re-observation test (empty when off).
    history: SonarHistory,
    newest: f64,
    stats: PipelineStats,
}

impl VehiclePipeline {
    /// A pipeline fusing with `fuser`, the paper's slop and keyframe gate.
    pub fn new(fuser: Arc<Fuser>) -> Self {
        Self::with_limits(fuser, SyncLimits::default())
    }

    /// [`Self::new`] with the synchroniser bounded by `limits`.
    pub fn with_limits(fuser: Arc<Fuser>, limits: SyncLimits) -> Self {
        let mode = fuser.params().mode;
        let vertical = match mode {
            FusionMode::SingleSonarCamera => Companion::Unused,
            FusionMode::StereoCamera | FusionMode::StereoOnly => Companion::Required,
        };
        let camera = match mode {
            FusionMode::StereoOnly => Companion::Unused,
            FusionMode::StereoCamera | FusionMode::SingleSonarCamera => Companion::Optional,
        };
        Self {
            fuser,
            sync: Synchroniser::new(SYNC_SLOP, vertical, camera, limits)
                .expect("SYNC_SLOP is positive and limits.max_items checked by the caller"),
            poses: PoseTrack::new(MAX_POSE_DISTANCE).expect("MAX_POSE_DISTANCE is positive"),
            gate: KeyframeGate::paper(),
            waiting: VecDeque::new(),
            history: SonarHistory::new(),
            newest: f64::NEG_INFINITY,
            stats: PipelineStats::default(),
        }
    }

    /// Its whole state, for a snapshot.
    pub fn state(&self) -> PipelineState {
        PipelineState {
            sync: self.sync.state(),
            poses: self.poses.samples().collect(),
            gate_reference: self.gate.reference(),
            waiting: self.waiting.iter().cloned().collect(),
            newest: self.newest,
            stats: self.stats,
            history: self.history.views().cloned().collect(),
        }
    }

    /// A pipeline fusing with `fuser` that carries on from `state` exactly as the pipeline
    /// it was taken from would have. Refuses a pose history that is not in time order or
    /// not finite.
    pub fn restore(fuser: Arc<Fuser>, limits: SyncLimits, state: PipelineState) -> Result<Self, IngestError> {
        let mut pipeline = Self::with_limits(fuser, limits);
        for (stamp, pose) in state.poses {
            pipeline.poses.push(stamp, pose)?;
        }
        pipeline.sync.restore(state.sync);
        pipeline.gate.set_reference(state.gate_reference);
        pipeline.waiting = state.waiting.into();
        pipeline.newest = state.newest;
        pipeline.stats = state.stats;
        for view in state.history {
            pipeline.history.push(view, usize::MAX);
        }
        Ok(pipeline)
    }

    /// Counts so far.
    pub fn stats(&self) -> PipelineStats {
        PipelineStats {
            unpaired: self.sync.unpaired(),
            sync_overflowed: self.sync.overflowed(),
            ..self.stats
        }
    }

    /// Accepts any item, its pose already `T_map_vehicle`. A camera frame without a mask
    /// adds nothing: the sets near it fuse with sonar alone.
    pub fn push(&mut self, data: SensorData) -> Result<Vec<FusedCloud>, IngestError> {
        match data {
            SensorData::Pose { stamp, pose } => self.push_pose(stamp, pose),
            SensorData::Ping { role, ping } => self.push_ping(role, ping),
            SensorData::Camera {
                stamp,
                mask: Some(mask),
                ..
            } => self.push_camera(CameraFrame::new(stamp, mask)?),
            SensorData::Camera { mask: None, .. } => {
                self.stats.frames_without_mask += 1;
                Ok(Vec::new())
            }
        }
    }

    /// Accepts a vehicle pose `T_map_vehicle`.
    pub fn push_pose(&mut self, stamp: f64, pose: Transform) -> Result<Vec<FusedCloud>, IngestError> {
        self.poses.push(stamp, pose)?;
        Ok(self.advance(stamp, false))
    }

    /// Accepts a sonar ping.
    pub fn push_ping(&mut self, role: SonarRole, ping: SonarPing) -> Result<Vec<FusedCloud>, IngestError> {
        let stamp = ping.stamp();
        match role {
            SonarRole::Horizontal => self.sync.push_horizontal(ping)?,
            SonarRole::Vertical => self.sync.push_vertical(ping)?,
        }
        Ok(self.advance(stamp, false))
    }

    /// Accepts a camera frame.
    pub fn push_camera(&mut self, frame: CameraFrame) -> Result<Vec<FusedCloud>, IngestError> {
        let camera = self.fuser.rig().camera.as_ref().ok_or(IngestError::NoCamera)?;
        let (w, h) = (frame.mask().width(), frame.mask().height());
        if (w, h) != (camera.model().width(), camera.model().height()) {
            return Err(IngestError::MaskSize {
                got_width: w,
                got_height: h,
                width: camera.model().width(),
                height: camera.model().height(),
            });
        }
        let stamp = frame.stamp();
        self.sync.push_camera(frame)?;
        Ok(self.advance(stamp, false))
    }

    /// Ends the streams: fuses everything still buffered.
    pub fn finish(&mut self) -> Vec<FusedCloud> {
        self.advance(self.newest, true)
    }

    fn advance(&mut self, stamp: f64, end: bool) -> Vec<FusedCloud> {
        self.newest = self.newest.max(stamp);
        let ready = if end {
            self.sync.flush()
        } else {
            self.sync.drain_ready()
        };
        self.stats.frame_sets += ready.len() as u64;
        self.waiting.extend(ready);
        let mut clouds = Vec::new();
        // A set waits for a pose at or after its time, so it is interpolated rather than
        // extrapolated, unless poses have fallen too far behind.
        while let Some(set) = self.waiting.front() {
            let t = set.horizontal.stamp();
            let pose_after = self.poses.latest_stamp().is_some_and(|p| p >= t);
            if !(end || pose_after || self.newest - t > MAX_POSE_DISTANCE) {
                break;
            }
            let set = self.waiting.pop_front().expect("front exists");
            if let Some(cloud) = self.fuse(&set) {
                clouds.push(cloud);
            }
        }
        // Poses older than anything that may still be fused are dropped; whatever happens
        // to the sensor streams, at most POSE_RETENTION seconds of poses are kept.
        let oldest_pending = [
            self.waiting.front().map(|s| s.horizontal.stamp()),
            self.sync.oldest_pending(),
            Some(self.sync.watermark() - SYNC_SLOP),
        ]
        .into_iter()
        .flatten()
        .fold(f64::INFINITY, f64::min);
        let retention = self
            .poses
            .latest_stamp()
            .map_or(f64::NEG_INFINITY, |t| t - POSE_RETENTION);
        self.poses
            .forget_before(retention.max(oldest_pending - MAX_POSE_DISTANCE));
        clouds
    }

    fn fuse(&mut self, set: &SyncedSet) -> Option<FusedCloud> {
        let t = set.horizontal.stamp();
        let pose = match self.poses.pose_at(t) {
            Ok(pose) => pose,
            Err(error) => {
                self.stats.without_pose += 1;
                tracing::warn!(stamp = t, %error, "frame set dropped: no pose");
                return None;
            }
        };
        if !self.gate.admit(&pose) {
            self.stats.not_keyframes += 1;
            return None;
        }
        let frames = FrameSet {
            horizontal: &set.horizontal,
            vertical: set.vertical.as_ref(),
            mask: set.camera.as_ref().map(CameraFrame::mask),
        };
        match self.fuser.fuse_after(&frames, &pose, &mut self.history) {
            Ok(cloud) => {
                self.stats.keyframes += 1;
                self.stats.sonar_only_keyframes += u64::from(cloud.sonar_only);
                Some(cloud)
            }
            Err(error) => {
                self.stats.fusion_failures += 1;
                tracing::warn!(stamp = t, %error, "frame set could not be fused");
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::FusionParams;

    #[test]
    fn pose_history_stays_bounded_without_sonar_data() {
        let rig = crate::preset::tank_rig();
        let mut pipeline = VehiclePipeline::new(Arc::new(Fuser::new(rig, FusionParams::tank()).unwrap()));
        for k in 0..3000 {
            let stamp = f64::from(k) / 50.0;
            assert!(
                pipeline
                    .push_pose(stamp, Transform::identity())
                    .unwrap()
                    .is_empty()
            );
        }
        // 60 s of poses at 50 Hz; only the last POSE_RETENTION seconds are kept.
        assert!(
            pipeline.poses.len() <= (POSE_RETENTION * 50.0) as usize + 2,
            "{}",
            pipeline.poses.len()
        );
    }
}
