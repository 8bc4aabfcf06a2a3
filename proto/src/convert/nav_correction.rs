//! Navigation corrections on the wire (`NavigationCorrection`), as requests carry them
//! and the log keeps them.

use crate::convert::{transform_from_wire, transform_to_wire};
use crate::v1;
use seamap_core::correction::NavCorrection;
use seamap_core::error::FieldError;

/// A vehicle's correction as a wire message.
pub fn nav_correction_to_wire(vehicle_id: &str, correction: &NavCorrection) -> v1::NavigationCorrection {
    let correction = match correction {
        NavCorrection::Trajectory(poses) => {
            v1::navigation_correction::Correction::Trajectory(v1::CorrectedTrajectory {
                poses: poses
                    .iter()
                    .map(|(stamp, pose)| v1::StampedTransform {
                        stamp_s: *stamp,
                        pose: Some(transform_to_wire(pose)),
                    })
                    .collect(),
            })
        }
        NavCorrection::Alignment { from, t_map_odom } => {
            v1::navigation_correction::Correction::Alignment(v1::OdomAlignment {
                from_s: (*from != f64::NEG_INFINITY).then_some(*from),
                t_map_odom: Some(transform_to_wire(t_map_odom)),
            })
        }
    };
    v1::NavigationCorrection {
        vehicle_id: vehicle_id.to_owned(),
        correction: Some(correction),
    }
}

/// A vehicle's id and its correction from a wire message: a correction set, every pose
/// set, finite and with a unit quaternion, stamps increasing; errors name the field.
pub fn nav_correction_from_wire(
    msg: Option<&v1::NavigationCorrection>,
) -> Result<(String, NavCorrection), FieldError> {
    const WHAT: &str = "navigation correction";
    let missing = |field: &str| FieldError::new(WHAT, field, "must be set");
    let msg = msg.ok_or_else(|| missing("correction"))?;
    let correction = match &msg.correction {
        None => return Err(missing("correction")),
        Some(v1::navigation_correction::Correction::Trajectory(t)) => NavCorrection::Trajectory(
            t.poses
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let field = format!("trajectory.poses[{i}].pose");
                    let pose = p.pose.as_ref().ok_or_else(|| missing(&field))?;
                    Ok((
                        p.stamp_s,
                        transform_from_wire(Some(pose)).map_err(|e| e.within(&field))?,
                    ))
                })
                .collect::<Result<_, FieldError>>()?,
        ),
        Some(v1::navigation_correction::Correction::Alignment(a)) => NavCorrection::Alignment {
            from: a.from_s.unwrap_or(f64::NEG_INFINITY),
            t_map_odom: transform_from_wire(Some(
                a.t_map_odom
                    .as_ref()
                    .ok_or_else(|| missing("alignment.t_map_odom"))?,
            ))
            .map_err(|e| e.within("alignment.t_map_odom"))?,
        },
    };
    correction.validate().map_err(|e| match &msg.correction {
        Some(v1::navigation_correction::Correction::Trajectory(_)) => e.within("trajectory"),
        _ => e.within("alignment"),
    })?;
    Ok((msg.vehicle_id.clone(), correction))
}

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::geometry::transform_from_xyz_rpy;

    #[test]
    fn corrections_round_trip_bit_for_bit_and_bad_ones_name_their_field() {
        let a = transform_from_xyz_rpy([1.0, -2.0, 0.5], [0.01, -0.02, 1.3]);
        let b = transform_from_xyz_rpy([1.5, -2.0, 0.5], [0.0, 0.0, 1.4]);
        for c in [
            NavCorrection::Trajectory(vec![(1.0, a), (2.5, b)]),
            NavCorrection::Alignment {
                from: f64::NEG_INFINITY,
                t_map_odom: a,
            },
            NavCorrection::Alignment {
                from: 7.25,
                t_map_odom: b,
            },
        ] {
            let wire = nav_correction_to_wire("rov-1", &c);
            let (vehicle, back) = nav_correction_from_wire(Some(&wire)).unwrap();
            assert_eq!((vehicle.as_str(), &back), ("rov-1", &c));
            // Read back again: the same bits (a logged correction replays exactly).
            let again = nav_correction_from_wire(Some(&nav_correction_to_wire("rov-1", &back))).unwrap();
            assert_eq!(again.1, c);
        }
        let field = |msg: v1::NavigationCorrection| nav_correction_from_wire(Some(&msg)).unwrap_err().field;
        assert_eq!(field(v1::NavigationCorrection::default()), "correction");
        let mut path = nav_correction_to_wire("r", &NavCorrection::Trajectory(vec![(1.0, a), (2.0, b)]));
        let Some(v1::navigation_correction::Correction::Trajectory(t)) = &mut path.correction else {
            unreachable!()
        };
        t.poses[1].stamp_s = 0.5;
        assert_eq!(field(path.clone()), "trajectory.poses[1].stamp");
        let Some(v1::navigation_correction::Correction::Trajectory(t)) = &mut path.correction else {
            unreachable!()
        };
        t.poses[1].stamp_s = 3.0;
        t.poses[1].pose.as_mut().unwrap().qw = 2.0;
        assert_eq!(field(path.clone()), "trajectory.poses[1].pose.qw");
        let Some(v1::navigation_correction::Correction::Trajectory(t)) = &mut path.correction else {
            unreachable!()
        };
        t.poses[1].pose = None;
        assert_eq!(field(path), "trajectory.poses[1].pose");
        let mut shift = nav_correction_to_wire(
            "r",
            &NavCorrection::Alignment {
                from: 0.0,
                t_map_odom: a,
            },
        );
        let Some(v1::navigation_correction::Correction::Alignment(al)) = &mut shift.correction else {
            unreachable!()
        };
        al.from_s = Some(f64::NAN);
        assert_eq!(field(shift.clone()), "alignment.from");
        let Some(v1::navigation_correction::Correction::Alignment(al)) = &mut shift.correction else {
            unreachable!()
        };
        al.from_s = None;
        al.t_map_odom = None;
        assert_eq!(field(shift), "alignment.t_map_odom");
    }
}
