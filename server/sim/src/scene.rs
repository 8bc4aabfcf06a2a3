//! Scene geometry: posed objects with acoustic and optical properties, and the water.

use nalgebra::Vector3;

use crate::Shape;
use seamap_core::geometry::{Point, Transform, box_corners};

/// One object of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// A name for messages.
    pub name: String,
    /// Its geometry, in its own frame.
    pub shape: Shape,
    /// Object frame → map frame.
    pub pose: Transform,
    /// Acoustic reflectivity, 0–1.
    pub reflectivity: f64,
    /// Optical albedo, 0–1: the fraction of light it reflects.
    pub albedo: f64,
    /// Its hue, 0–1 per channel (red, green, blue); `albedo × colour` is the reflectance of
    /// each channel. White, `[1, 1, 1]`, unless told.
    pub colour: [f64; 3],
    /// Instance label in camera masks (0: never segmented, e.g. walls and floor).
    pub label: u16,
    /// Whether maps are scored against it (tank walls and floor are not).
    pub ground_truth: bool,
}

impl SceneObject {
    /// A sphere at `centre` (map frame): a scored, segmentable target.
    pub fn sphere(centre: Point, radius: f64, reflectivity: f64, label: u16) -> Self {
        Self {
            name: format!("sphere {label}"),
            shape: Shape::Sphere { radius },
            pose: Transform::translation(centre.x, centre.y, centre.z),
            reflectivity,
            albedo: 0.6,
            colour: [1.0; 3],
            label,
            ground_truth: true,
        }
    }
}

/// The water between the sensors and the scene, by its inherent optical properties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Water {
    /// Beam attenuation coefficient `c` per metre (clear ≈ 0.1, turbid harbour ≈ 2).
    pub attenuation_per_m: f64,
    /// Backscattering coefficient `b_b` per metre: the part of the scattering turned back
    /// towards the lamp (pure water ≈ 0.001; particles scatter about 2 % of their light
    /// backwards, so coastal and harbour water ≈ 0.02 × the scattering). Never above `c`.
    pub backscattering_per_m: f64,
}

impl Default for Water {
    fn default() -> Self {
        Self {
            attenuation_per_m: 0.1,
            backscattering_per_m: 0.002,
        }
    }
}

impl Water {
    /// The fraction of the lamp's light that survives the path out to `d` metres and back.
    pub fn two_way(&self, d: f64) -> f64 {
        (-2.0 * self.attenuation_per_m * d).exp()
    }

    /// The veiling light the water between the camera and `d` metres scatters back, in
    /// units of the radiance of a white Lambertian surface under the same lamp. Single
    /// scattering of a lamp at the camera, each metre returning `π β(π) ≈ b_b / 2` (the
    /// back hemisphere taken as isotropic), attenuated out and back:
    /// `(b_b / 2) ∫₀ᵈ e^(−2 c r) dr = b_b / (4 c) · (1 − e^(−2 c d))`, `b_b d / 2` as `c → 0`.
    /// Unbounded water (`d = ∞`) gives `b_b / (4 c)`: since `b_b` grows with `c`, the veil
    /// is about 0.4 % of the lamp's light in any particle-laden water, and turbidity
    /// hides an object mainly by dimming it, `e^(−2 c d)`, below the veil and the noise.
    pub fn veil(&self, d: f64) -> f64 {
        let c = self.attenuation_per_m;
        let b_b = self.backscattering_per_m;
        // Water that scatters nothing back has no veil at any distance (also for c = 0 at
        // d = ∞, which the forms below would make 0 · ∞ or 0 / 0).
        if b_b == 0.0 {
            return 0.0;
        }
        if c * d < 1e-9 {
            return 0.5 * b_b * d;
        }
        if d.is_infinite() {
            return b_b / (4.0 * c);
        }
        b_b / (4.0 * c) * (1.0 - self.two_way(d))
    }
}

/// The first surface a ray meets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, metres.
    pub distance: f64,
    /// Unit normal at the hit, map frame, facing the ray.
    pub normal: Vector3<f64>,
    /// Index of the object.
    pub object: usize,
}

/// A scene prepared for casting many rays: each object's inverse pose as a matrix and a
/// bounding sphere (map frame) that rejects most rays before the exact test.
#[derive(Debug)]
pub struct RayCaster<'a> {
    objects: Vec<Prepared<'a>>,
}

#[derive(Debug)]
struct Prepared<'a> {
    shape: &'a Shape,
    /// Rotation map → object, and the object's origin in the map frame.
    to_local: nalgebra::Matrix3<f64>,
    origin: Vector3<f64>,
    to_map: nalgebra::Matrix3<f64>,
    /// Bounding sphere, map frame; `None` for unbounded shapes.
    bound: Option<(Vector3<f64>, f64)>,
}

impl<'a> RayCaster<'a> {
    /// Prepares a scene.
    pub fn new(scene: &'a Scene) -> Self {
        let objects = scene
            .objects
            .iter()
            .map(|o| {
                let to_map = *o.pose.rotation.to_rotation_matrix().matrix();
                let bound = o.shape.local_bounds().map(|(lo, hi)| {
                    let centre = o.pose * Point::from((lo.coords + hi.coords) * 0.5);
                    (centre.coords, 0.5 * (hi - lo).norm())
                });
                Prepared {
                    shape: &o.shape,
                    to_local: to_map.transpose(),
                    origin: o.pose.translation.vector,
                    to_map,
                    bound,
                }
            })
            .collect();
        Self { objects }
    }

    /// The first hit of the ray `origin + t·dir` (`dir` unit length, `t > 0`), map frame.
    pub fn first_hit(&self, origin: &Point, dir: &Vector3<f64>) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (k, p) in self.objects.iter().enumerate() {
            if let Some((c, r)) = p.bound {
                // The ray misses the bounding sphere, or meets it beyond the best hit.
                let oc = c - origin.coords;
                let along = oc.dot(dir);
                let miss2 = oc.norm_squared() - along * along;
                if miss2 > r * r || along + r < 0.0 || best.is_some_and(|h| along - r > h.distance) {
                    continue;
                }
            }
            let o = Point::from(p.to_local * (origin.coords - p.origin));
            let d = p.to_local * dir;
            let Some((t, n)) = p.shape.intersect(&o, &d) else {
                continue;
            };
            if best.is_none_or(|h| t < h.distance) {
                best = Some(Hit {
                    distance: t,
                    normal: p.to_map * n,
                    object: k,
                });
            }
        }
        best
    }
}

/// A set of objects in water.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    /// The objects.
    pub objects: Vec<SceneObject>,
    /// The water.
    pub water: Water,
    /// The box (map frame) maps are scored in, where the scene says: like the paper's,
    /// it keeps walls and floor out. Otherwise [`Scene::scored_region`] pads the
    /// ground truth's bounds.
    pub scored_box: Option<(Point, Point)>,
}

impl Scene {
    /// The first hit of the ray `origin + t·dir` (`dir` unit length, `t > 0`), map frame.
    /// For many rays, prepare a [`RayCaster`] once instead.
    pub fn first_hit(&self, origin: &Point, dir: &Vector3<f64>) -> Option<Hit> {
        RayCaster::new(self).first_hit(origin, dir)
    }

    /// Distance from a point (map frame) to the nearest ground-truth surface, metres.
    pub fn distance_to_surface(&self, p: &Point) -> f64 {
        self.objects
            .iter()
            .filter(|o| o.ground_truth)
            .map(|o| o.shape.distance(&o.pose.inverse_transform_point(p)))
            .fold(f64::INFINITY, f64::min)
    }

    /// The region maps are scored in: the scene's scored box, or else the ground truth's
    /// bounds grown by `pad` metres; `None` with neither.
    pub fn scored_region(&self, pad: f64) -> Option<(Point, Point)> {
        self.scored_box.or_else(|| {
            self.ground_truth_bounds()
                .map(|(lo, hi)| (lo.map(|v| v - pad), hi.map(|v| v + pad)))
        })
    }

    /// The axis-aligned box (map frame) around every bounded ground-truth object; `None`
    /// without one.
    pub fn ground_truth_bounds(&self) -> Option<(Point, Point)> {
        let mut out: Option<(Point, Point)> = None;
        for o in self.objects.iter().filter(|o| o.ground_truth) {
            let Some((lo, hi)) = o.shape.local_bounds() else {
                continue;
            };
            for c in box_corners(&lo, &hi) {
                let p = o.pose * c;
                out = Some(match out {
                    None => (p, p),
                    Some((a, b)) => (a.inf(&p), b.sup(&p)),
                });
            }
        }
        out
    }

    /// A demo scene ahead of a vehicle at the origin looking along +x: three balls at
    /// the tank's distances (1.5–2.6 m) and heights.
    pub fn demo() -> Self {
        let ball = |x, y, z, r, label| SceneObject::sphere(Point::new(x, y, z), r, 0.9, label);
        Self {
            objects: vec![
                ball(1.6, 0.15, 0.05, 0.12, 1),
                ball(2.2, -0.25, 0.12, 0.18, 2),
                ball(2.6, 0.5, -0.1, 0.2, 3),
            ],
            water: Water::default(),
            scored_box: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::geometry::transform_from_xyz_rpy;

    #[test]
    fn rays_meet_the_nearest_object_through_its_pose() {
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
        // A pole lying along y (rolled 90°), 2 m ahead: hit from the front, normal −x.
        let pole = SceneObject {
            name: "pole".into(),
            shape: Shape::Cylinder {
                radius: 0.05,
                length: 1.0,
            },
            pose: transform_from_xyz_rpy([2.0, 0.0, 0.0], [std::f64::consts::FRAC_PI_2, 0.0, 0.0]),
            reflectivity: 0.8,
            albedo: 0.5,
            colour: [1.0; 3],
            label: 1,
            ground_truth: true,
        };
        let scene = Scene {
            objects: vec![pole],
            ..Scene::default()
        };
        let hit = scene
            .first_hit(&Point::new(0.0, 0.4, 0.0), &Vector3::x())
            .unwrap();
        assert!((hit.distance - 1.95).abs() < 1e-12 && (hit.normal + Vector3::x()).norm() < 1e-12);
        assert!(
            scene
                .first_hit(&Point::new(0.0, 0.6, 0.0), &Vector3::x())
                .is_none(),
            "past its end"
        );
        assert!((scene.distance_to_surface(&Point::new(2.0, 0.0, 0.3)) - 0.25).abs() < 1e-12);
    }
}
