//! Frames and coordinates shared by every stage.
//!
//! All poses are rigid transforms `T_a_b` (maps coordinates in frame `b` to frame `a`), in
//! metres and radians. Frames: `map` (world), `vehicle` (x forward, y left, z up), each
//! sonar (x forward, y left, z up in the sonar's own fan plane) and the camera's optical
//! frame (x right, y down, z forward).

mod aligned_box;
mod spherical;

pub use aligned_box::{box_corners, inside_box};
pub use spherical::{bearing_of, sonar_point};

/// A rigid transform, metres and radians.
pub type Transform = nalgebra::Isometry3<f64>;
/// A point, metres, in the frame its variable name says.
pub type Point = nalgebra::Point3<f64>;

/// Builds a transform from a translation (metres) and roll, pitch, yaw (radians,
/// applied about fixed x, then y, then z: `R = Rz(yaw) Ry(pitch) Rx(roll)`).
pub fn transform_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Transform {
    Transform::from_parts(
        nalgebra::Translation3::new(xyz[0], xyz[1], xyz[2]),
        nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// The pose a fraction `s` of the way from `a` to `b` (lerp of the translations, slerp of
/// the rotations); `s` outside 0–1 extrapolates at constant velocity.
pub fn blend_poses(a: &Transform, b: &Transform, s: f64) -> Transform {
    let translation = a.translation.vector.lerp(&b.translation.vector, s);
    let rotation = a.rotation * (a.rotation.inverse() * b.rotation).powf(s);
    Transform::from_parts(translation.into(), rotation)
}

/// How far `b` is from `a`: the distance between their origins, metres, and the angle of
/// the rotation between them, radians.
pub fn pose_difference(a: &Transform, b: &Transform) -> (f64, f64) {
    let delta = a.inverse() * b;
    (delta.translation.vector.norm(), delta.rotation.angle())
}

/// A rigid transform from a translation (metres) and a quaternion (w, x, y, z): every
/// number finite and the quaternion of unit length within 1e−3 (it is then normalised,
/// unless it is of unit length to rounding already). Errors name the field of a `what` (`x` … `qz`).
pub fn rigid_transform(
    what: &'static str,
    xyz: [f64; 3],
    wxyz: [f64; 4],
) -> Result<Transform, crate::error::FieldError> {
    use crate::error::{FieldError, finite};
    for (field, v) in ["x", "y", "z"].into_iter().zip(xyz) {
        finite(what, field, v)?;
    }
    for (field, v) in ["qw", "qx", "qy", "qz"].into_iter().zip(wxyz) {
        finite(what, field, v)?;
    }
    let q = nalgebra::Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    let norm = q.norm();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(FieldError::new(
            what,
            "qw",
            format_args!("the quaternion (w, x, y, z) has norm {norm}, expected 1"),
        ));
    }
    // A quaternion already of unit length to rounding is kept as it is, so a transform
    // read back from what it was written as is the same bits (a logged correction replays
    // exactly); any other is normalised.
    let rotation = if (q.norm_squared() - 1.0).abs() <= 8.0 * f64::EPSILON {
        nalgebra::Unit::new_unchecked(q)
    } else {
        nalgebra::UnitQuaternion::from_quaternion(q)
    };
    Ok(Transform::from_parts(
        nalgebra::Translation3::new(xyz[0], xyz[1], xyz[2]),
        rotation,
    ))
}
