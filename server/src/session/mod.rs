//! Per-vehicle time handling before fusion: approximate-time synchronisation of the two
//! pings and the camera frame, pose interpolation at ping time, and the keyframe gate.

mod keyframe_gate;
mod pose_track;
mod synchroniser;

pub use keyframe_gate::KeyframeGate;
pub use pose_track::{PoseError, PoseTrack};
pub use synchroniser::{StreamError, SyncedSet, Synchroniser};
