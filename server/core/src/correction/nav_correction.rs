//! A correction of one vehicle's navigation, as a SLAM back end or a localisation node
//! sends it.

use crate::error::FieldError;
use crate::geometry::{Transform, blend_poses};

const WHAT: &str = "navigation correction";

/// Poses in one trajectory correction at most (an hour at 25 Hz).
pub const MAX_TRAJECTORY_POSES: usize = 90_000;

/// A new estimate of where one vehicle was.
#[derive(Debug, Clone, PartialEq)]
pub enum NavCorrection {
    /// A back end's re-estimated trajectory over a time range (a loop closure): map-frame
    /// poses `T_map_vehicle` with strictly increasing stamps. Every keyframe stamped within
    /// `[first, last]` is placed at the trajectory interpolated at its stamp (lerp and
    /// slerp between the two poses around it, however far apart they are).
    Trajectory(Vec<(f64, Transform)>),
    /// The vehicle's navigation frame's place in the map, `T_map_odom` (REP 105's
    /// `map → odom`), for every keyframe stamped `from` or later: such a keyframe is at
    /// `T_map_odom · T_odom_vehicle`, the second being the pose the vehicle sent. `from`
    /// may be −∞ (the whole run: a vehicle aligned to a shared map after the fact).
    Alignment {
        /// The first stamp it applies to, seconds; −∞ for all.
        from: f64,
        /// The transform.
        t_map_odom: Transform,
    },
}

fn finite_transform(field: String, t: &Transform) -> Result<(), FieldError> {
    let values = t.translation.vector.iter().chain(t.rotation.coords.iter());
    if values.clone().all(|v| v.is_finite()) && (t.rotation.coords.norm() - 1.0).abs() <= 1e-6 {
        Ok(())
    } else {
        Err(FieldError::new(
            WHAT,
            field,
            format_args!("must be finite with a unit quaternion, got {t:?}"),
        ))
    }
}

impl NavCorrection {
    /// Refuses a trajectory with no pose, too many, a non-finite value or stamps that do
    /// not increase, and an alignment with a NaN or +∞ `from`; errors name the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        match self {
            NavCorrection::Trajectory(poses) => {
                if poses.is_empty() || poses.len() > MAX_TRAJECTORY_POSES {
                    return Err(FieldError::new(
                        WHAT,
                        "poses",
                        format_args!("must hold 1 to {MAX_TRAJECTORY_POSES} poses, got {}", poses.len()),
                    ));
                }
                for (i, (stamp, pose)) in poses.iter().enumerate() {
                    if !stamp.is_finite() {
                        return Err(FieldError::new(
                            WHAT,
                            format!("poses[{i}].stamp"),
                            format_args!("must be finite, got {stamp}"),
                        ));
                    }
                    if i > 0 && *stamp <= poses[i - 1].0 {
                        return Err(FieldError::new(
                            WHAT,
                            format!("poses[{i}].stamp"),
                            format_args!(
                                "must be after the pose before ({} s), got {stamp} s",
                                poses[i - 1].0
                            ),
                        ));
                    }
                    finite_transform(format!("poses[{i}].pose"), pose)?;
                }
                Ok(())
            }
            NavCorrection::Alignment { from, t_map_odom } => {
                if from.is_nan() || *from == f64::INFINITY {
                    return Err(FieldError::new(
                        WHAT,
                        "from",
                        format_args!("must be a time or −∞, got {from}"),
                    ));
                }
                finite_transform("t_map_odom".into(), t_map_odom)
            }
        }
    }

    /// The stamps it covers, `[first, last]` (an alignment's last is +∞).
    pub fn range(&self) -> (f64, f64) {
        match self {
            NavCorrection::Trajectory(poses) => (poses[0].0, poses[poses.len() - 1].0),
            NavCorrection::Alignment { from, .. } => (*from, f64::INFINITY),
        }
    }

    /// Whether it places a keyframe stamped `stamp`.
    pub fn covers(&self, stamp: f64) -> bool {
        let (first, last) = self.range();
        first <= stamp && stamp <= last
    }

    /// Where it puts a keyframe stamped `stamp` (covered) whose vehicle sent `odom_pose`.
    pub(crate) fn place(&self, stamp: f64, odom_pose: &Transform) -> Transform {
        match self {
            NavCorrection::Trajectory(poses) => {
                let after = poses.partition_point(|(s, _)| *s < stamp);
                match poses.get(after) {
                    Some((s, pose)) if *s == stamp || after == 0 => return *pose,
                    _ => {}
                }
                let (t0, a) = &poses[after - 1];
                match poses.get(after) {
                    Some((t1, b)) => blend_poses(a, b, (stamp - t0) / (t1 - t0)),
                    None => *a,
                }
            }
            NavCorrection::Alignment { t_map_odom, .. } => t_map_odom * odom_pose,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::transform_from_xyz_rpy;

    #[test]
    fn trajectories_interpolate_and_alignments_compose() {
        let a = transform_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
        let b = transform_from_xyz_rpy([2.0, 0.0, 0.0], [0.0, 0.0, 0.2]);
        let path = NavCorrection::Trajectory(vec![(1.0, a), (3.0, b)]);
        assert_eq!(path.range(), (1.0, 3.0));
        assert!(path.covers(1.0) && path.covers(3.0) && !path.covers(3.01));
        let mid = path.place(2.0, &Transform::identity());
        assert!((mid.translation.vector.x - 1.0).abs() < 1e-12);
        assert!((mid.rotation.angle() - 0.1).abs() < 1e-12);
        assert_eq!(path.place(3.0, &Transform::identity()), b);
        let shift = NavCorrection::Alignment {
            from: f64::NEG_INFINITY,
            t_map_odom: b,
        };
        assert!(shift.covers(-1e9));
        assert_eq!(shift.place(0.0, &a), b * a);
    }

    #[test]
    fn bad_corrections_are_refused_naming_the_field() {
        let p = Transform::identity();
        let field = |c: NavCorrection| c.validate().unwrap_err().field;
        assert_eq!(field(NavCorrection::Trajectory(vec![])), "poses");
        assert_eq!(
            field(NavCorrection::Trajectory(vec![(1.0, p), (1.0, p)])),
            "poses[1].stamp"
        );
        assert_eq!(
            field(NavCorrection::Trajectory(vec![(f64::NAN, p)])),
            "poses[0].stamp"
        );
        let mut nan = p;
        nan.translation.vector.y = f64::NAN;
        assert_eq!(
            field(NavCorrection::Trajectory(vec![(0.0, p), (1.0, nan)])),
            "poses[1].pose"
        );
        let mut skewed = p;
        skewed.rotation = nalgebra::Unit::new_unchecked(nalgebra::Quaternion::new(1.1, 0.0, 0.0, 0.0));
        assert_eq!(
            field(NavCorrection::Alignment {
                from: 0.0,
                t_map_odom: skewed
            }),
            "t_map_odom"
        );
        assert_eq!(
            field(NavCorrection::Alignment {
                from: f64::NAN,
                t_map_odom: p
            }),
            "from"
        );
    }
}
