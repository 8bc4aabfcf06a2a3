//! Per-vehicle time handling before fusion: approximate-time synchronisation of the two
//! pings and the camera frame, pose interpolation at ping time, and the keyframe gate.

mod keyframe_gate;
mod pose_track;
mod synchroniser;
mod vehicle_pipeline;

pub use keyframe_gate::KeyframeGate;
pub use pose_track::{PoseError, PoseTrack};
pub use synchroniser::{Companion, Stream, StreamError, SyncedSet, Synchroniser};
pub use vehicle_pipeline::{
    IngestError, MAX_POSE_DISTANCE, POSE_RETENTION, PipelineStats, SYNC_SLOP, VehiclePipeline,
};
