//! Vehicle poses and rigid transforms on the wire.

use crate::v1;

use seamap_core::error::{FieldError, finite};
use seamap_core::geometry::{Transform, rigid_transform};

const WHAT: &str = "pose";

/// A pose `T_map_vehicle` at `stamp` seconds as a wire message.
pub fn pose_to_wire(stamp: f64, pose: &Transform) -> v1::Pose {
    let t = transform_to_wire(pose);
    v1::Pose {
        stamp_s: stamp,
        x: t.x,
        y: t.y,
        z: t.z,
        qw: t.qw,
        qx: t.qx,
        qy: t.qy,
        qz: t.qz,
    }
}

/// A stamp and pose from a wire message. Every number must be finite and the quaternion
/// of unit length within 1e-3 (it is then normalised exactly).
pub fn pose_from_wire(msg: &v1::Pose) -> Result<(f64, Transform), FieldError> {
    finite(WHAT, "stamp_s", msg.stamp_s)?;
    let pose = rigid_transform(WHAT, [msg.x, msg.y, msg.z], [msg.qw, msg.qx, msg.qy, msg.qz])?;
    Ok((msg.stamp_s, pose))
}

/// A transform as a wire message.
pub fn transform_to_wire(t: &Transform) -> v1::Transform {
    let (p, q) = (t.translation.vector, t.rotation.quaternion());
    v1::Transform {
        x: p.x,
        y: p.y,
        z: p.z,
        qw: q.w,
        qx: q.i,
        qy: q.j,
        qz: q.k,
    }
}

/// A transform from a wire message; unset, or an all-zero quaternion, is the identity
/// rotation. Otherwise checked as [`pose_from_wire`] checks poses.
pub fn transform_from_wire(msg: Option<&v1::Transform>) -> Result<Transform, FieldError> {
    let Some(m) = msg else {
        return Ok(Transform::identity());
    };
    let q = if [m.qw, m.qx, m.qy, m.qz] == [0.0; 4] {
        [1.0, 0.0, 0.0, 0.0]
    } else {
        [m.qw, m.qx, m.qy, m.qz]
    };
    rigid_transform("transform", [m.x, m.y, m.z], q)
}

/// A rigid transform from a translation and a quaternion (w, x, y, z) that must be finite
/// and of unit length within 1e-3.
#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::geometry::transform_from_xyz_rpy;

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
