//! Sonar polar measurements ↔ Cartesian points (paper Eq. sonar3D).

use super::Point;

/// The point at range `r` (m), bearing `theta` and elevation `phi` (rad) in a sonar frame:
/// `P = r (cos φ cos θ, cos φ sin θ, sin φ)`.
#[inline]
pub fn sonar_point(r: f64, theta: f64, phi: f64) -> Point {
    let (sin_t, cos_t) = theta.sin_cos();
    let (sin_p, cos_p) = phi.sin_cos();
    Point::new(r * cos_p * cos_t, r * cos_p * sin_t, r * sin_p)
}

/// The bearing (rad) under which a sonar sees a point of its own frame.
#[inline]
pub fn bearing_of(p: &Point) -> f64 {
    p.y.atan2(p.x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polar_round_trip() {
        let p = sonar_point(2.0, 0.3, -0.1);
        assert!((p.coords.norm() - 2.0).abs() < 1e-12);
        assert!((bearing_of(&p) - 0.3).abs() < 1e-12);
        assert!(((p.z / 2.0).asin() + 0.1).abs() < 1e-12);
    }
}
