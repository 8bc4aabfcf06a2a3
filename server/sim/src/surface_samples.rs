//! The ground truth as surface samples: points spread over each scored object's surface
//! about one `pitch` apart, each carrying the area it stands for. Completeness
//! (`eval::score_map`) is the share of that area a map reaches.
//!
//! Each sample stands for a patch of the surface whose area is known exactly, so a sum
//! over samples is an area even where a mesh's thin triangles crowd samples together.

use nalgebra::Vector3;

use crate::{Scene, Shape};
use seamap_core::geometry::{Point, box_corners, inside_box};

/// A point on a true surface and the area it stands for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceSample {
    /// Map frame, metres.
    pub position: Point,
    /// Square metres.
    pub area: f64,
    /// The object it lies on: its index in [`Scene::objects`].
    pub object: usize,
}

impl Scene {
    /// Samples of every ground-truth surface inside `region` (map frame, inclusive), about
    /// `pitch` metres apart. Unbounded planes are sampled where they cross the region.
    pub fn surface_samples(&self, pitch: f64, region: &(Point, Point)) -> Vec<SurfaceSample> {
        let (lo, hi) = region;
        let mut out = Vec::new();
        for (object, o) in self.objects.iter().enumerate().filter(|(_, o)| o.ground_truth) {
            // The region in the object's frame, as a box around its corners (planes only).
            let corners = box_corners(lo, hi).map(|c| o.pose.inverse_transform_point(&c));
            let local_region = corners
                .iter()
                .skip(1)
                .fold((corners[0], corners[0]), |(a, b), c| (a.inf(c), b.sup(c)));
            o.shape.surface_samples(pitch, &local_region, &mut |p, area| {
                let position = o.pose * p;
                if inside_box(&position, lo, hi) {
                    out.push(SurfaceSample {
                        position,
                        area,
                        object,
                    });
                }
            });
        }
        out
    }
}

/// How many equal steps of at most `pitch` cover `length` (at least one).
fn steps(length: f64, pitch: f64) -> usize {
    ((length / pitch).ceil() as usize).max(1)
}

/// Cell centres of `n` equal steps over `[a, b]`.
fn centres(a: f64, b: f64, n: usize) -> impl Iterator<Item = f64> {
    let step = (b - a) / n as f64;
    (0..n).map(move |i| a + (i as f64 + 0.5) * step)
}

impl Shape {
    /// Calls `emit(point, area)` for samples of the surface in the shape's frame. `region`
    /// (local frame) bounds only the unbounded plane.
    pub(crate) fn surface_samples(
        &self,
        pitch: f64,
        region: &(Point, Point),
        emit: &mut dyn FnMut(Point, f64),
    ) {
        use std::f64::consts::TAU;
        match self {
            Shape::Sphere { radius } => {
                // Fibonacci lattice: equal areas, near-even spacing.
                let area = 2.0 * TAU * radius * radius;
                let n = steps(area, pitch * pitch);
                let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
                for i in 0..n {
                    let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
                    let r = (1.0 - z * z).sqrt();
                    let phi = golden * i as f64;
                    emit(
                        Point::from(Vector3::new(r * phi.cos(), r * phi.sin(), z) * *radius),
                        area / n as f64,
                    );
                }
            }
            Shape::Cylinder { radius, length } => {
                let h = 0.5 * length;
                let around = steps(TAU * radius, pitch);
                let along = steps(*length, pitch);
                let side = TAU * radius * length / (around * along) as f64;
                for z in centres(-h, h, along) {
                    for t in centres(0.0, TAU, around) {
                        emit(Point::new(radius * t.cos(), radius * t.sin(), z), side);
                    }
                }
                // Each cap as rings of equal width, each ring cut into equal sectors.
                let rings = steps(*radius, pitch);
                let width = radius / rings as f64;
                for rho in centres(0.0, *radius, rings) {
                    let ring_area = TAU * rho * width;
                    let sectors = steps(TAU * rho, pitch);
                    for t in centres(0.0, TAU, sectors) {
                        for z in [-h, h] {
                            emit(
                                Point::new(rho * t.cos(), rho * t.sin(), z),
                                ring_area / sectors as f64,
                            );
                        }
                    }
                }
            }
            Shape::Cuboid { size } => {
                for axis in 0..3 {
                    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                    let (nu, nv) = (steps(size[u], pitch), steps(size[v], pitch));
                    let area = size[u] * size[v] / (nu * nv) as f64;
                    for a in centres(-0.5 * size[u], 0.5 * size[u], nu) {
                        for b in centres(-0.5 * size[v], 0.5 * size[v], nv) {
                            for side in [-0.5, 0.5] {
                                let mut p = Point::origin();
                                p[axis] = side * size[axis];
                                p[u] = a;
                                p[v] = b;
                                emit(p, area);
                            }
                        }
                    }
                }
            }
            Shape::Plane => {
                let (lo, hi) = region;
                if lo.z > 0.0 || hi.z < 0.0 {
                    return;
                }
                let (nx, ny) = (steps(hi.x - lo.x, pitch), steps(hi.y - lo.y, pitch));
                let area = (hi.x - lo.x) * (hi.y - lo.y) / (nx * ny) as f64;
                for x in centres(lo.x, hi.x, nx) {
                    for y in centres(lo.y, hi.y, ny) {
                        emit(Point::new(x, y, 0.0), area);
                    }
                }
            }
            Shape::Mesh(mesh) => {
                for [a, b, c] in mesh.triangles() {
                    // n² sub-triangles of the n-fold subdivision, one sample at each centroid.
                    let (ab, ac) = (b - a, c - a);
                    let longest = ab.norm().max(ac.norm()).max((c - b).norm());
                    let n = steps(longest, pitch);
                    let area = 0.5 * ab.cross(&ac).norm() / (n * n) as f64;
                    let at = |s: f64, t: f64| a + ab * (s / n as f64) + ac * (t / n as f64);
                    for i in 0..n {
                        for j in 0..n - i {
                            let (i, j) = (i as f64, j as f64);
                            emit(at(i + 1.0 / 3.0, j + 1.0 / 3.0), area);
                            if i + j + 2.0 <= n as f64 {
                                emit(at(i + 2.0 / 3.0, j + 2.0 / 3.0), area);
                            }
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{SceneObject, TriangleMesh};
    use seamap_core::geometry::transform_from_xyz_rpy;
    use std::f64::consts::PI;
    use std::sync::Arc;

    fn scene_of(shape: Shape, xyz: [f64; 3], rpy: [f64; 3]) -> Scene {
        Scene {
            objects: vec![SceneObject {
                shape,
                pose: transform_from_xyz_rpy(xyz, rpy),
                ..SceneObject::sphere(Point::origin(), 1.0, 0.9, 1)
            }],
            ..Scene::default()
        }
    }

    /// Every sample lies on its surface, the areas add up to the surface's, and no two
    /// samples are further from their nearest neighbour than the pitch allows.
    fn check(scene: &Scene, pitch: f64, region: (Point, Point), area: f64) {
        let samples = scene.surface_samples(pitch, &region);
        assert!(!samples.is_empty());
        let total: f64 = samples.iter().map(|s| s.area).sum();
        assert!(
            (total - area).abs() < 1e-9 * area.max(1.0),
            "area {total} vs {area}"
        );
        for s in &samples {
            assert!(
                scene.distance_to_surface(&s.position) < 1e-9,
                "{s:?} off the surface"
            );
            assert!(inside_box(&s.position, &region.0, &region.1));
            let nearest = samples
                .iter()
                .filter(|o| o.position != s.position)
                .map(|o| (o.position - s.position).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest <= 1.5 * pitch, "a sample {nearest} m from the next");
        }
    }

    #[test]
    fn samples_cover_each_shape_with_its_exact_area() {
        let pitch = 0.05;
        let all = (Point::new(-9.0, -9.0, -9.0), Point::new(9.0, 9.0, 9.0));
        let (r, l) = (0.3, 0.5);
        check(
            &scene_of(Shape::Sphere { radius: r }, [1.0, 2.0, 0.0], [0.0; 3]),
            pitch,
            all,
            4.0 * PI * r * r,
        );
        check(
            &scene_of(
                Shape::Cylinder { radius: r, length: l },
                [1.0, 0.0, 0.0],
                [0.3, 1.0, 0.0],
            ),
            pitch,
            all,
            2.0 * PI * r * l + 2.0 * PI * r * r,
        );
        let size = [0.2, 0.4, 0.7];
        check(
            &scene_of(Shape::Cuboid { size }, [0.0, 0.0, 1.0], [0.0, 0.0, 0.5]),
            pitch,
            all,
            2.0 * (size[0] * size[1] + size[1] * size[2] + size[0] * size[2]),
        );
        // A plane through the region: the slice inside it, here a 2 × 3 m floor.
        let region = (Point::new(0.0, 0.0, -1.2), Point::new(2.0, 3.0, 0.5));
        let floor = scene_of(Shape::Plane, [0.0, 0.0, -1.0], [0.0; 3]);
        check(&floor, pitch, region, 6.0);
        // A plane missing the region has no samples.
        assert!(
            scene_of(Shape::Plane, [0.0, 0.0, 2.0], [0.0; 3])
                .surface_samples(pitch, &region)
                .is_empty()
        );
        // A mesh: a long thin triangle and a right one.
        let p = Point::new;
        let mesh = TriangleMesh::new(vec![
            [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.0, 0.03, 0.0)],
            [p(0.0, 0.0, 0.5), p(0.4, 0.0, 0.5), p(0.0, 0.4, 0.5)],
        ])
        .unwrap();
        check(
            &scene_of(Shape::Mesh(Arc::new(mesh)), [0.0; 3], [0.0; 3]),
            pitch,
            all,
            0.5 * 0.03 + 0.5 * 0.16,
        );
    }

    #[test]
    fn the_region_keeps_only_the_samples_inside_it() {
        let scene = scene_of(Shape::Sphere { radius: 0.5 }, [0.0; 3], [0.0; 3]);
        let upper = (Point::new(-1.0, -1.0, 0.0), Point::new(1.0, 1.0, 1.0));
        let samples = scene.surface_samples(0.02, &upper);
        let area: f64 = samples.iter().map(|s| s.area).sum();
        let half = 2.0 * PI * 0.25;
        assert!((area - half).abs() < 0.01 * half, "{area} vs {half}");
        assert!(samples.iter().all(|s| s.position.z >= 0.0));
    }
}
