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
