//! Vehicle poses on the wire.

use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use seamap_proto::v1;

use crate::error::{FieldError, finite};
use crate::geometry::Transform;

const WHAT: &str = "pose";

/// A pose `T_map_vehicle` at `stamp` seconds as a wire message.
pub fn pose_to_wire(stamp: f64, pose: &Transform) -> v1::Pose {
    let (t, q) = (pose.translation.vector, pose.rotation.quaternion());
    v1::Pose {
        stamp_s: stamp,
        x: t.x,
        y: t.y,
        z: t.z,
        qw: q.w,
        qx: q.i,
        qy: q.j,
        qz: q.k,
    }
}

/// A stamp and pose from a wire message. Every number must be finite and the quaternion
/// of unit length within 1e-3 (it is then normalised exactly).
pub fn pose_from_wire(msg: &v1::Pose) -> Result<(f64, Transform), FieldError> {
    for (field, v) in [
        ("stamp_s", msg.stamp_s),
        ("x", msg.x),
        ("y", msg.y),
        ("z", msg.z),
        ("qw", msg.qw),
        ("qx", msg.qx),
        ("qy", msg.qy),
        ("qz", msg.qz),
    ] {
        finite(WHAT, field, v)?;
    }
    let q = Quaternion::new(msg.qw, msg.qx, msg.qy, msg.qz);
    let norm = q.norm();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(FieldError::new(
            WHAT,
            "qw",
            format_args!("the quaternion (w, x, y, z) has norm {norm}, expected 1"),
        ));
    }
    let pose = Transform::from_parts(
        Translation3::new(msg.x, msg.y, msg.z),
        UnitQuaternion::from_quaternion(q),
    );
    Ok((msg.stamp_s, pose))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::transform_from_xyz_rpy;

    #[test]
    fn poses_survive_the_wire_and_nan_or_unnormalised_ones_are_refused() {
        let pose = transform_from_xyz_rpy([1.0, -2.0, 0.5], [0.1, -0.2, 2.0]);
        let (stamp, back) = pose_from_wire(&pose_to_wire(3.25, &pose)).unwrap();
        assert_eq!(stamp, 3.25);
        assert!((back.to_matrix() - pose.to_matrix()).abs().max() < 1e-12);
        let mut bad = pose_to_wire(1.0, &pose);
        bad.y = f64::NAN;
        assert!(pose_from_wire(&bad).unwrap_err().to_string().contains("y"));
        let mut bad = pose_to_wire(1.0, &pose);
        bad.qw *= 2.0;
        assert!(pose_from_wire(&bad).unwrap_err().to_string().contains("norm"));
    }
}
