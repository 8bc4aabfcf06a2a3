//! One vehicle's path from raw streams to what the map takes: synchronise, look up the
//! pose, gate keyframes, fuse; and point clouds of other sensors placed at their pose.

use std::collections::VecDeque;
use std::sync::Arc;

use crate::correction::VehicleCloud;
use crate::error::FieldError;
use crate::fusion::{FrameSet, FusedCloud, Fuser, FusionMode, SonarHistory};
use crate::geometry::{Point, Transform};
use crate::mapping::{Scan, ScanPoint};
use crate::sensors::{CameraFrame, PointCloud, SensorData, SonarPing, SonarRole};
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
    /// Point clouds placed at their pose (those without a pose are in `without_pose`).
    pub point_clouds: u64,
}

/// What the pipeline hands the map, in the order it is to be inserted.
#[derive(Debug, Clone, PartialEq)]
pub enum MapInput {
    /// A fused keyframe.
    Keyframe(FusedCloud),
    /// A point cloud placed at its pose.
    Cloud(PlacedCloud),
}

/// A point cloud in the map frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedCloud {
    /// The cloud's stamp, seconds.
    pub stamp: f64,
    /// The vehicle's pose at `stamp`, `T_map_vehicle`.
    pub vehicle_pose: Transform,
    /// Its points (noise variance 1 / confidence) and the sensor's origin, map frame.
    pub scan: Scan,
}

impl MapInput {
    /// Its stamp, seconds.
    pub fn stamp(&self) -> f64 {
        match self {
            MapInput::Keyframe(cloud) => cloud.stamp,
            MapInput::Cloud(cloud) => cloud.stamp,
        }
    }

    /// The vehicle's pose at its stamp, `T_map_vehicle`.
    pub fn vehicle_pose(&self) -> &Transform {
        match self {
            MapInput::Keyframe(cloud) => &cloud.vehicle_pose,
            MapInput::Cloud(cloud) => &cloud.vehicle_pose,
        }
    }

    /// The fused keyframe, if it is one.
    pub fn into_keyframe(self) -> Option<FusedCloud> {
        match self {
            MapInput::Keyframe(cloud) => Some(cloud),
            MapInput::Cloud(_) => None,
        }
    }

    /// Its scan for the map.
    pub fn scan(&self) -> Scan {
        match self {
            MapInput::Keyframe(cloud) => Scan::from(cloud),
            MapInput::Cloud(cloud) => cloud.scan.clone(),
        }
    }

    /// What a keyframe store keeps of it for a vehicle registered with `alignment`
    /// (`T_map_odom`): its stamp, the pose the vehicle sent (`T_odom_vehicle`) and its
    /// points in the vehicle frame.
    pub fn into_keyframe_parts(self, alignment: &Transform) -> (f64, Transform, VehicleCloud) {
        let (stamp, vehicle_pose) = (self.stamp(), *self.vehicle_pose());
        let cloud = VehicleCloud::of_scan(&self.into_scan(), &vehicle_pose);
        (stamp, alignment.inverse() * vehicle_pose, cloud)
    }

    /// Its scan for the map, taken out (a placed cloud's without a copy).
    pub fn into_scan(self) -> Scan {
        match self {
            MapInput::Keyframe(cloud) => Scan::from(&cloud),
            MapInput::Cloud(cloud) => cloud.scan,
        }
    }
}

/// One vehicle's stream state. Push messages in any interleaving (each sensor stream in
/// time order; point clouds in any order); keyframe clouds come out as soon as their
/// inputs are final, point clouds once a pose at or after their time came.
#[derive(Debug)]
pub struct VehiclePipeline {
    fuser: Arc<Fuser>,
    sync: Synchroniser,
    poses: PoseTrack,
    gate: KeyframeGate,
    waiting: VecDeque<SyncedSet>,
    /// Point clouds waiting for a pose, in arrival order.
    clouds: VecDeque<PointCloud>,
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
            clouds: VecDeque::new(),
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
            clouds: self.clouds.iter().cloned().collect(),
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
        pipeline.clouds = state.clouds.into();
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
    pub fn push(&mut self, data: SensorData) -> Result<Vec<MapInput>, IngestError> {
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
            SensorData::Cloud(cloud) => Ok(self.push_cloud(cloud)),
        }
    }

    /// Accepts a point cloud of another sensor.
    pub fn push_cloud(&mut self, cloud: PointCloud) -> Vec<MapInput> {
        let stamp = cloud.stamp();
        self.clouds.push_back(cloud);
        self.advance(stamp, false)
    }

    /// Accepts a vehicle pose `T_map_vehicle`.
    pub fn push_pose(&mut self, stamp: f64, pose: Transform) -> Result<Vec<MapInput>, IngestError> {
        self.poses.push(stamp, pose)?;
        Ok(self.advance(stamp, false))
    }

    /// Accepts a sonar ping.
    pub fn push_ping(&mut self, role: SonarRole, ping: SonarPing) -> Result<Vec<MapInput>, IngestError> {
        let stamp = ping.stamp();
        match role {
            SonarRole::Horizontal => self.sync.push_horizontal(ping)?,
            SonarRole::Vertical => self.sync.push_vertical(ping)?,
        }
        Ok(self.advance(stamp, false))
    }

    /// Accepts a camera frame.
    pub fn push_camera(&mut self, frame: CameraFrame) -> Result<Vec<MapInput>, IngestError> {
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
    pub fn finish(&mut self) -> Vec<MapInput> {
        self.advance(self.newest, true)
    }

    fn advance(&mut self, stamp: f64, end: bool) -> Vec<MapInput> {
        self.newest = self.newest.max(stamp);
        let ready = if end {
            self.sync.flush()
        } else {
            self.sync.drain_ready()
        };
        self.stats.frame_sets += ready.len() as u64;
        self.waiting.extend(ready);
        let mut out = Vec::new();
        // A set or cloud waits for a pose at or after its time, so it is interpolated
        // rather than extrapolated, unless poses have fallen too far behind.
        let posed = |t: f64, poses: &PoseTrack, newest: f64| {
            end || poses.latest_stamp().is_some_and(|p| p >= t) || newest - t > MAX_POSE_DISTANCE
        };
        while let Some(set) = self.waiting.front() {
            if !posed(set.horizontal.stamp(), &self.poses, self.newest) {
                break;
            }
            let set = self.waiting.pop_front().expect("front exists");
            if let Some(cloud) = self.fuse(&set) {
                out.push(MapInput::Keyframe(cloud));
            }
        }
        while let Some(cloud) = self.clouds.front() {
            if !posed(cloud.stamp(), &self.poses, self.newest) {
                break;
            }
            let cloud = self.clouds.pop_front().expect("front exists");
            if let Some(placed) = self.place(&cloud) {
                out.push(MapInput::Cloud(placed));
            }
        }
        // Poses older than anything that may still be fused are dropped; whatever happens
        // to the sensor streams, at most POSE_RETENTION seconds of poses are kept.
        let oldest_pending = [
            self.waiting.front().map(|s| s.horizontal.stamp()),
            self.clouds.iter().map(PointCloud::stamp).reduce(f64::min),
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
        out
    }

    /// A cloud in the map frame: each point `T_map_vehicle(t) · T_vehicle_sensor · p`,
    /// its noise variance 1 / confidence, its rays from the sensor's origin.
    fn place(&mut self, cloud: &PointCloud) -> Option<PlacedCloud> {
        let t = cloud.stamp();
        let pose = self.pose_for(t, "point cloud")?;
        let t_map_sensor = pose * cloud.t_vehicle_sensor();
        let points = cloud
            .points()
            .iter()
            .zip(cloud.confidence())
            .map(|(p, &confidence)| ScanPoint {
                position: t_map_sensor * Point::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])),
                noise_var: 1.0 / f64::from(confidence),
            })
            .collect();
        self.stats.point_clouds += 1;
        Some(PlacedCloud {
            stamp: t,
            vehicle_pose: pose,
            scan: Scan {
                origin: t_map_sensor * Point::origin(),
                points,
            },
        })
    }

    /// The pose at `t`; `None` (counted, and logged naming `what` was dropped) when no
    /// pose is near enough.
    fn pose_for(&mut self, t: f64, what: &str) -> Option<Transform> {
        match self.poses.pose_at(t) {
            Ok(pose) => Some(pose),
            Err(error) => {
                self.stats.without_pose += 1;
                tracing::warn!(stamp = t, %error, "{what} dropped: no pose");
                None
            }
        }
    }

    fn fuse(&mut self, set: &SyncedSet) -> Option<FusedCloud> {
        let t = set.horizontal.stamp();
        let pose = self.pose_for(t, "frame set")?;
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
    fn a_point_cloud_waits_for_its_pose_and_is_placed_by_the_definition() {
        use crate::geometry::transform_from_xyz_rpy;
        let rig = crate::preset::tank_rig();
        let fuser = Arc::new(Fuser::new(rig, FusionParams::tank()).unwrap());
        let mut pipeline = VehiclePipeline::new(Arc::clone(&fuser));
        let a = transform_from_xyz_rpy([1.0, 2.0, -0.5], [0.0, 0.0, 0.2]);
        let b = transform_from_xyz_rpy([1.4, 2.2, -0.5], [0.0, 0.1, 0.6]);
        let mount = transform_from_xyz_rpy([0.3, 0.0, -0.1], [0.0, 0.4, 0.0]);
        let points = vec![[2.0, 0.5, -0.25], [3.5, -1.0, 0.75]];
        let cloud = PointCloud::new(1.25, mount, points.clone(), vec![4.0, 0.5]).unwrap();
        assert!(pipeline.push_pose(1.0, a).unwrap().is_empty());
        // No pose at or after 1.25 s yet: the cloud waits, and a snapshot keeps it.
        assert!(pipeline.push(SensorData::Cloud(cloud)).unwrap().is_empty());
        let mut pipeline = VehiclePipeline::restore(fuser, SyncLimits::default(), pipeline.state()).unwrap();
        let out = pipeline.push_pose(1.5, b).unwrap();
        let [MapInput::Cloud(placed)] = out.as_slice() else {
            panic!("{out:?}")
        };
        // T_map_vehicle at 1.25 s: halfway, translation lerped and rotation slerped.
        let s = 0.5;
        let pose = Transform::from_parts(
            a.translation.vector.lerp(&b.translation.vector, s).into(),
            a.rotation.slerp(&b.rotation, s),
        );
        assert!(
            (placed.vehicle_pose.to_homogeneous() - pose.to_homogeneous())
                .abs()
                .max()
                < 1e-12
        );
        let t_map_sensor = pose * mount;
        assert!(
            (placed.scan.origin - t_map_sensor.translation.vector)
                .coords
                .norm()
                < 1e-12
        );
        for ((p, got), noise) in points.iter().zip(&placed.scan.points).zip([0.25, 2.0]) {
            let want = t_map_sensor * Point::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            assert!((got.position - want).norm() < 1e-12, "{got:?} against {want}");
            assert_eq!(got.noise_var, noise);
        }
        assert_eq!(pipeline.stats().point_clouds, 1);
    }

    #[test]
    fn a_point_cloud_too_far_from_any_pose_is_dropped_and_counted() {
        let rig = crate::preset::tank_rig();
        let mut pipeline = VehiclePipeline::new(Arc::new(Fuser::new(rig, FusionParams::tank()).unwrap()));
        pipeline.push_pose(0.0, Transform::identity()).unwrap();
        let cloud = PointCloud::new(3.0, Transform::identity(), vec![[1.0; 3]], vec![1.0]).unwrap();
        assert!(pipeline.push_cloud(cloud).is_empty());
        assert!(pipeline.push_pose(3.6, Transform::identity()).unwrap().is_empty());
        let stats = pipeline.stats();
        assert_eq!((stats.point_clouds, stats.without_pose), (0, 1));
    }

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
