//! A vehicle's pose stream, interpolated at any ping time.

use std::collections::VecDeque;

use crate::error::{FieldError, positive};
use crate::geometry::{Transform, blend_poses};

/// Why no pose could be given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// No pose has been received yet.
    #[error("no pose received yet")]
    Empty,
    /// The time is too far from every pose sample to interpolate or extrapolate.
    #[error("no pose within {limit} s of t = {stamp} s (nearest pose at {nearest} s)")]
    TooFar {
        /// The requested time, seconds.
        stamp: f64,
        /// The nearest pose sample, seconds.
        nearest: f64,
        /// The limit, seconds.
        limit: f64,
    },
    /// A pose older than (or as old as) the last one was pushed.
    #[error("pose at t = {stamp} s is not after the previous pose at {last} s")]
    OutOfOrder {
        /// Its stamp.
        stamp: f64,
        /// The last accepted stamp.
        last: f64,
    },
    /// A stamp or a component is not finite.
    #[error("pose at t = {stamp} s has a non-finite value")]
    NotFinite {
        /// Its stamp.
        stamp: f64,
    },
}

/// Time-ordered poses `T_map_vehicle` with interpolation (lerp + slerp).
#[derive(Debug, Clone)]
pub struct PoseTrack {
    poses: VecDeque<(f64, Transform)>,
    max_distance: f64,
}

impl PoseTrack {
    /// A track that answers only within `max_distance` seconds (0.5) of a pose sample.
    pub fn new(max_distance: f64) -> Result<Self, FieldError> {
        positive("pose track", "max_distance", max_distance)?;
        Ok(Self {
            poses: VecDeque::new(),
            max_distance,
        })
    }

    /// Appends a pose; stamps must increase strictly.
    pub fn push(&mut self, stamp: f64, pose: Transform) -> Result<(), PoseError> {
        let finite = stamp.is_finite()
            && pose
                .translation
                .vector
                .iter()
                .chain(pose.rotation.coords.iter())
                .all(|v| v.is_finite());
        if !finite {
            return Err(PoseError::NotFinite { stamp });
        }
        if let Some(&(last, _)) = self.poses.back()
            && stamp <= last
        {
            return Err(PoseError::OutOfOrder { stamp, last });
        }
        self.poses.push_back((stamp, pose));
        Ok(())
    }

    /// The poses held, oldest first.
    pub fn samples(&self) -> impl Iterator<Item = (f64, Transform)> + '_ {
        self.poses.iter().copied()
    }

    /// Number of poses held.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Stamp of the newest pose, seconds.
    pub fn latest_stamp(&self) -> Option<f64> {
        self.poses.back().map(|(t, _)| *t)
    }

    /// True when no pose is held.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The pose at time `t`: interpolated between the two samples around it, or
    /// extrapolated at constant velocity from the last two; refused when `t` is more than
    /// the limit away from the nearest sample.
    pub fn pose_at(&self, t: f64) -> Result<Transform, PoseError> {
        if !t.is_finite() {
            return Err(PoseError::NotFinite { stamp: t });
        }
        let n = self.poses.len();
        if n == 0 {
            return Err(PoseError::Empty);
        }
        let after = self.poses.partition_point(|(s, _)| *s < t);
        let nearest = [after.checked_sub(1), (after < n).then_some(after)]
            .into_iter()
            .flatten()
            .map(|k| self.poses[k].0)
            .min_by(|a, b| (a - t).abs().total_cmp(&(b - t).abs()))
            .expect("at least one pose");
        if (nearest - t).abs() > self.max_distance {
            return Err(PoseError::TooFar {
                stamp: t,
                nearest,
                limit: self.max_distance,
            });
        }
        if n == 1 {
            return Ok(self.poses[0].1);
        }
        // The two samples to blend: around t, or the end pair for extrapolation.
        let k = after.clamp(1, n - 1);
        let (t0, a) = self.poses[k - 1];
        let (t1, b) = self.poses[k];
        Ok(blend_poses(&a, &b, (t - t0) / (t1 - t0)))
    }

    /// Drops samples no longer needed for times ≥ `t` (keeps the one just before).
    pub fn forget_before(&mut self, t: f64) {
        while self.poses.len() > 2 && self.poses[1].0 <= t {
            self.poses.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::transform_from_xyz_rpy;

    fn track() -> PoseTrack {
        let mut t = PoseTrack::new(0.5).unwrap();
        t.push(0.0, transform_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
            .unwrap();
        t.push(1.0, transform_from_xyz_rpy([1.0, 2.0, 0.0], [0.0, 0.0, 0.4]))
            .unwrap();
        t
    }

    #[test]
    fn interpolates_translation_and_rotation() {
        let p = track().pose_at(0.25).unwrap();
        assert!((p.translation.vector - nalgebra::Vector3::new(0.25, 0.5, 0.0)).norm() < 1e-12);
        assert!((p.rotation.euler_angles().2 - 0.1).abs() < 1e-12);
    }

    #[test]
    fn extrapolates_up_to_the_limit_and_refuses_beyond() {
        let t = track();
        let p = t.pose_at(1.4).unwrap();
        assert!((p.translation.vector.x - 1.4).abs() < 1e-12);
        assert!((p.rotation.euler_angles().2 - 0.56).abs() < 1e-12);
        assert_eq!(
            t.pose_at(1.6),
            Err(PoseError::TooFar {
                stamp: 1.6,
                nearest: 1.0,
                limit: 0.5
            })
        );
        assert!(matches!(t.pose_at(-0.7), Err(PoseError::TooFar { .. })));
        assert_eq!(PoseTrack::new(0.5).unwrap().pose_at(0.0), Err(PoseError::Empty));
        assert!(matches!(t.pose_at(f64::NAN), Err(PoseError::NotFinite { .. })));
    }

    #[test]
    fn refuses_a_gap_longer_than_twice_the_limit() {
        let mut t = track();
        t.push(3.0, transform_from_xyz_rpy([3.0, 0.0, 0.0], [0.0; 3]))
            .unwrap();
        assert!(matches!(
            t.pose_at(2.0),
            Err(PoseError::TooFar { nearest: 1.0, .. })
        ));
        assert!(t.pose_at(2.6).is_ok());
    }

    #[test]
    fn refuses_a_bad_limit() {
        assert_eq!(PoseTrack::new(-1.0).unwrap_err().field, "max_distance");
        assert_eq!(PoseTrack::new(f64::NAN).unwrap_err().field, "max_distance");
    }

    #[test]
    fn refuses_out_of_order_and_non_finite_poses() {
        let mut t = track();
        assert_eq!(
            t.push(1.0, Transform::identity()),
            Err(PoseError::OutOfOrder {
                stamp: 1.0,
                last: 1.0
            })
        );
        assert!(matches!(
            t.push(f64::NAN, Transform::identity()),
            Err(PoseError::NotFinite { .. })
        ));
        let bad = transform_from_xyz_rpy([f64::INFINITY, 0.0, 0.0], [0.0; 3]);
        assert!(matches!(t.push(2.0, bad), Err(PoseError::NotFinite { .. })));
    }
}
