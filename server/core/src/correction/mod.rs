//! Maps that follow corrected navigation: a loop closure's re-estimated trajectory, a
//! localisation node's `map → odom`, a vehicle aligned to a shared map after the fact.
//!
//! Every mapped keyframe is kept with what re-placing it needs ([`KeyframeStore`]: its
//! points in the vehicle frame, the pose its vehicle sent, the pose it is integrated at).
//! A [`NavCorrection`] updates its vehicle's [`VehiclePlacement`] (the newest correction
//! covering a stamp decides where a keyframe of that stamp goes); every keyframe it moves
//! by more than a [`MoveTolerance`] is re-integrated exactly ([`reintegrate`]): both map
//! families are sums of per-keyframe terms (`mapping/scan_terms.rs`), so its terms at the
//! old pose come out and those at the new pose go in.

mod keyframe_store;
mod nav_correction;
mod placement;
mod reintegration;

pub use keyframe_store::{
    CorrectionError, CorrectionPlan, KeyframeMove, KeyframeStore, MoveTolerance, StoredKeyframe, VehicleCloud,
};
pub use nav_correction::{MAX_TRAJECTORY_POSES, NavCorrection};
pub use placement::VehiclePlacement;
pub use reintegration::{
    BATCH_POINTS, MoveTerms, apply_moves, batches, check_moves, move_terms, reintegrate,
};
