//! Scene geometry: spheres with a label, an acoustic reflectivity and a position.

use nalgebra::Vector3;

use crate::geometry::Point;

/// A sphere in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre, map frame, metres.
    pub centre: Point,
    /// Radius, metres.
    pub radius: f64,
    /// Acoustic reflectivity, 0–1.
    pub reflectivity: f64,
    /// Instance label in camera masks (0: never segmented).
    pub label: u16,
}

/// The first surface a ray meets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, metres.
    pub distance: f64,
    /// Outward unit normal at the hit.
    pub normal: Vector3<f64>,
    /// Which object.
    pub object: usize,
}

/// A set of objects.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    /// The objects.
    pub spheres: Vec<Sphere>,
}

impl Scene {
    /// The first hit of the ray `origin + t·dir` (`dir` unit length, `t > 0`).
    pub fn first_hit(&self, origin: &Point, dir: &Vector3<f64>) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (k, s) in self.spheres.iter().enumerate() {
            let oc = origin - s.centre;
            let b = oc.dot(dir);
            let c = oc.norm_squared() - s.radius * s.radius;
            let disc = b * b - c;
            if disc < 0.0 {
                continue;
            }
            let sq = disc.sqrt();
            let t = if -b - sq > 1e-9 { -b - sq } else { -b + sq };
            if t <= 1e-9 || best.is_some_and(|h| h.distance <= t) {
                continue;
            }
            let normal = (origin + dir * t - s.centre) / s.radius;
            best = Some(Hit {
                distance: t,
                normal,
                object: k,
            });
        }
        best
    }

    /// Distance from a point to the nearest object surface, metres.
    pub fn distance_to_surface(&self, p: &Point) -> f64 {
        self.spheres
            .iter()
            .map(|s| ((p - s.centre).norm() - s.radius).abs())
            .fold(f64::INFINITY, f64::min)
    }

    /// A demo scene ahead of a vehicle at the origin looking along +x: three balls at
    /// the tank's distances (1.5–2.6 m) and heights.
    pub fn demo() -> Self {
        let ball = |x, y, z, r, label| Sphere {
            centre: Point::new(x, y, z),
            radius: r,
            reflectivity: 0.9,
            label,
        };
        Self {
            spheres: vec![
                ball(1.6, 0.15, 0.05, 0.12, 1),
                ball(2.2, -0.25, 0.12, 0.18, 2),
                ball(2.6, 0.5, -0.1, 0.2, 3),
            ],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_meets_the_nearest_sphere_surface() {
        let scene = Scene::demo();
        let hit = scene
            .first_hit(
                &Point::origin(),
                &(Point::new(1.6, 0.15, 0.05).coords.normalize()),
            )
            .unwrap();
        let d = Point::new(1.6, 0.15, 0.05).coords.norm() - 0.12;
        assert!((hit.distance - d).abs() < 1e-12);
        assert_eq!(hit.object, 0);
        assert!(scene.first_hit(&Point::origin(), &-Vector3::x()).is_none());
    }
}
