//! Primitive shapes in their own frame: ray intersection with the surface normal, and the
//! exact distance from a point to the surface (for scoring maps).

use std::sync::Arc;

use nalgebra::Vector3;

use crate::mesh::TriangleMesh;
use seamap_core::geometry::Point;

/// Rays start this far past a surface to avoid re-hitting it.
const EPS: f64 = 1e-9;

/// A shape in its local frame, metres.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A sphere at the origin.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A capped cylinder along local z, centred at the origin (a disk when short).
    Cylinder {
        /// Radius.
        radius: f64,
        /// Length along z.
        length: f64,
    },
    /// A box centred at the origin.
    Cuboid {
        /// Edge lengths along x, y, z.
        size: [f64; 3],
    },
    /// The plane z = 0 (both sides).
    Plane,
    /// A triangle mesh.
    Mesh(Arc<TriangleMesh>),
}

/// Where a local ray meets a shape: distance along the unit ray and the unit normal facing
/// the ray.
pub(crate) type LocalHit = (f64, Vector3<f64>);

fn facing(n: Vector3<f64>, d: &Vector3<f64>) -> Vector3<f64> {
    if n.dot(d) > 0.0 { -n } else { n }
}

impl Shape {
    /// The first intersection of `o + t·d` (unit `d`, `t > 0`) with the surface.
    pub(crate) fn intersect(&self, o: &Point, d: &Vector3<f64>) -> Option<LocalHit> {
        match self {
            Shape::Sphere { radius } => {
                let b = o.coords.dot(d);
                let c = o.coords.norm_squared() - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                let t = [-b - sq, -b + sq].into_iter().find(|t| *t > EPS)?;
                Some((t, facing((o + d * t).coords / *radius, d)))
            }
            Shape::Cylinder { radius, length } => {
                let h = 0.5 * length;
                let mut best: Option<LocalHit> = None;
                let mut keep = |t: f64, n: Vector3<f64>| {
                    if t > EPS && best.is_none_or(|(b, _)| t < b) {
                        best = Some((t, facing(n, d)));
                    }
                };
                // Side: x² + y² = r², |z| ≤ h.
                let a = d.x * d.x + d.y * d.y;
                if a > 0.0 {
                    let b = o.x * d.x + o.y * d.y;
                    let c = o.x * o.x + o.y * o.y - radius * radius;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        for t in [(-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a] {
                            let p = o + d * t;
                            if p.z.abs() <= h {
                                keep(t, Vector3::new(p.x, p.y, 0.0) / *radius);
                            }
                        }
                    }
                }
                // Caps: z = ±h, x² + y² ≤ r².
                if d.z != 0.0 {
                    for z in [-h, h] {
                        let t = (z - o.z) / d.z;
                        let p = o + d * t;
                        if p.x * p.x + p.y * p.y <= radius * radius {
                            keep(t, Vector3::z() * z.signum());
                        }
                    }
                }
                best
            }
            Shape::Cuboid { size } => {
                // Slabs: the ray is inside all three between the largest entry and the
                // smallest exit.
                let (mut t_in, mut t_out) = (f64::NEG_INFINITY, f64::INFINITY);
                let (mut n_in, mut n_out) = (Vector3::zeros(), Vector3::zeros());
                for a in 0..3 {
                    let h = 0.5 * size[a];
                    if d[a] == 0.0 {
                        if o[a].abs() > h {
                            return None;
                        }
                        continue;
                    }
                    let (t0, t1) = ((-h - o[a]) / d[a], (h - o[a]) / d[a]);
                    let (near, far) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
                    let mut axis = Vector3::zeros();
                    axis[a] = 1.0;
                    if near > t_in {
                        t_in = near;
                        n_in = axis;
                    }
                    if far < t_out {
                        t_out = far;
                        n_out = axis;
                    }
                }
                if t_in > t_out {
                    return None;
                }
                if t_in > EPS {
                    Some((t_in, facing(n_in, d)))
                } else if t_out > EPS {
                    Some((t_out, facing(n_out, d)))
                } else {
                    None
                }
            }
            Shape::Plane => {
                if d.z == 0.0 {
                    return None;
                }
                let t = -o.z / d.z;
                (t > EPS).then(|| (t, facing(Vector3::z(), d)))
            }
            Shape::Mesh(mesh) => mesh.intersect(o, d).map(|(t, n)| (t, facing(n, d))),
        }
    }

    /// The local axis-aligned box around the shape; `None` for the unbounded plane.
    pub(crate) fn local_bounds(&self) -> Option<(Point, Point)> {
        let half = |h: [f64; 3]| Some((Point::from(-Vector3::from(h)), Point::from(Vector3::from(h))));
        match self {
            Shape::Sphere { radius } => half([*radius; 3]),
            Shape::Cylinder { radius, length } => half([*radius, *radius, 0.5 * length]),
            Shape::Cuboid { size } => half(size.map(|s| 0.5 * s)),
            Shape::Plane => None,
            Shape::Mesh(mesh) => Some(mesh.bounds()),
        }
    }

    /// The distance from a local point to the surface (not the solid: 0 only on it).
    pub(crate) fn distance(&self, p: &Point) -> f64 {
        match self {
            Shape::Sphere { radius } => (p.coords.norm() - radius).abs(),
            Shape::Cylinder { radius, length } => {
                let dr = p.x.hypot(p.y) - radius;
                let dz = p.z.abs() - 0.5 * length;
                if dr <= 0.0 && dz <= 0.0 {
                    (-dr).min(-dz)
                } else {
                    dr.max(0.0).hypot(dz.max(0.0))
                }
            }
            Shape::Cuboid { size } => {
                let q = Vector3::new(
                    p.x.abs() - 0.5 * size[0],
                    p.y.abs() - 0.5 * size[1],
                    p.z.abs() - 0.5 * size[2],
                );
                let outside = q.map(|v| v.max(0.0)).norm();
                let inside = q.max().min(0.0);
                if outside > 0.0 { outside } else { -inside }
            }
            Shape::Plane => p.z.abs(),
            Shape::Mesh(mesh) => mesh.distance(p),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hit(shape: &Shape, o: [f64; 3], d: [f64; 3]) -> Option<(f64, [f64; 3])> {
        let d = Vector3::from(d).normalize();
        shape
            .intersect(&Point::from(o), &d)
            .map(|(t, n)| (t, [n.x, n.y, n.z]))
    }

    fn close(a: Option<(f64, [f64; 3])>, t: f64, n: [f64; 3]) -> bool {
        a.is_some_and(|(ta, na)| {
            (ta - t).abs() < 1e-12 && na.iter().zip(n).all(|(x, y)| (x - y).abs() < 1e-12)
        })
    }

    #[test]
    fn rays_meet_each_primitive_where_geometry_says() {
        let sphere = Shape::Sphere { radius: 0.5 };
        assert!(close(
            hit(&sphere, [-2.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            1.5,
            [-1.0, 0.0, 0.0]
        ));
        assert!(
            close(
                hit(&sphere, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
                0.5,
                [0.0, 0.0, -1.0]
            ),
            "from inside, normal faces the ray"
        );
        assert_eq!(hit(&sphere, [-2.0, 0.6, 0.0], [1.0, 0.0, 0.0]), None);
        let pole = Shape::Cylinder {
            radius: 0.1,
            length: 2.0,
        };
        assert!(close(
            hit(&pole, [-1.0, 0.0, 0.5], [1.0, 0.0, 0.0]),
            0.9,
            [-1.0, 0.0, 0.0]
        ));
        assert!(
            close(
                hit(&pole, [0.05, 0.0, 3.0], [0.0, 0.0, -1.0]),
                2.0,
                [0.0, 0.0, 1.0]
            ),
            "the cap"
        );
        assert_eq!(
            hit(&pole, [-1.0, 0.0, 1.5], [1.0, 0.0, 0.0]),
            None,
            "above the pole"
        );
        let cube = Shape::Cuboid {
            size: [1.0, 2.0, 4.0],
        };
        assert!(close(
            hit(&cube, [0.0, -3.0, 0.0], [0.0, 1.0, 0.0]),
            2.0,
            [0.0, -1.0, 0.0]
        ));
        assert!(close(
            hit(&cube, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            0.5,
            [-1.0, 0.0, 0.0]
        ));
        assert_eq!(hit(&cube, [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]), None);
        assert!(close(
            hit(&Shape::Plane, [0.0, 0.0, 2.0], [0.0, 0.0, -1.0]),
            2.0,
            [0.0, 0.0, 1.0]
        ));
        assert_eq!(hit(&Shape::Plane, [0.0, 0.0, 2.0], [1.0, 0.0, 0.0]), None);
    }

    #[test]
    fn distances_to_each_surface_are_exact() {
        let p = |x, y, z| Point::new(x, y, z);
        assert!((Shape::Sphere { radius: 1.0 }.distance(&p(0.0, 3.0, 0.0)) - 2.0).abs() < 1e-12);
        assert!((Shape::Sphere { radius: 1.0 }.distance(&p(0.0, 0.2, 0.0)) - 0.8).abs() < 1e-12);
        let pole = Shape::Cylinder {
            radius: 0.1,
            length: 2.0,
        };
        assert!((pole.distance(&p(0.5, 0.0, 0.0)) - 0.4).abs() < 1e-12);
        assert!(
            (pole.distance(&p(0.4, 0.0, 1.4)) - 0.5).abs() < 1e-12,
            "off the rim: hypot(0.3, 0.4)"
        );
        assert!(
            (pole.distance(&p(0.0, 0.0, 0.95)) - 0.05).abs() < 1e-12,
            "inside, near the cap"
        );
        let cube = Shape::Cuboid {
            size: [2.0, 2.0, 2.0],
        };
        assert!((cube.distance(&p(4.0, 5.0, 0.0)) - 5.0).abs() < 1e-12);
        assert!((cube.distance(&p(0.9, 0.0, 0.0)) - 0.1).abs() < 1e-12);
        assert!((Shape::Plane.distance(&p(3.0, 4.0, -0.25)) - 0.25).abs() < 1e-12);
    }
}
