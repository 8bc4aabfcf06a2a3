//! Camera rendering: the instance label image a perfect segmenter would give.

use rayon::prelude::*;

use crate::geometry::{Point, Transform};
use crate::sensors::{CameraMount, LabelImage, Pixel, RayTable};
use crate::sim::{RayCaster, Scene};

/// Labels every pixel whose ray first meets a labelled object, for the vehicle at
/// `t_map_vehicle`.
pub fn render_mask(
    scene: &Scene,
    camera: &CameraMount,
    rays: &RayTable,
    t_map_vehicle: &Transform,
) -> LabelImage {
    let (w, h) = (camera.model().width(), camera.model().height());
    let t_map_camera = t_map_vehicle * camera.t_vehicle_camera();
    let origin = t_map_camera * Point::origin();
    // Rows in parallel; each pixel's label depends on nothing else, so the image is the
    // same whatever the thread count.
    let caster = &RayCaster::new(scene);
    let labels: Vec<u16> = (0..h)
        .into_par_iter()
        .flat_map_iter(|row| {
            (0..w).map(move |col| {
                let Some(ray) = rays.ray(Pixel { col, row }) else {
                    return 0;
                };
                let dir = (t_map_camera.rotation * ray).normalize();
                caster
                    .first_hit(&origin, &dir)
                    .map_or(0, |hit| scene.objects[hit.object].label)
            })
        })
        .collect();
    LabelImage::new(w, h, labels).expect("rendered masks have the camera's size")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::transform_from_xyz_rpy;
    use crate::sensors::PinholeCamera;
    use crate::sim::{SceneObject, Shape};

    /// Whether `p` lies inside the convex polygon `hull` (counter-clockwise or clockwise).
    fn inside(hull: &[(f64, f64)], p: (f64, f64)) -> bool {
        let cross = |a: (f64, f64), b: (f64, f64)| (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
        let signs: Vec<f64> = (0..hull.len())
            .map(|i| cross(hull[i], hull[(i + 1) % hull.len()]))
            .collect();
        signs.iter().all(|s| *s >= 0.0) || signs.iter().all(|s| *s <= 0.0)
    }

    /// Convex hull (monotone chain).
    fn hull(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
        pts.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
            (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
        };
        let mut h: Vec<(f64, f64)> = Vec::new();
        for pass in 0..2 {
            let start = h.len();
            let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
                Box::new(pts.iter())
            } else {
                Box::new(pts.iter().rev())
            };
            for &p in iter {
                while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 0.0 {
                    h.pop();
                }
                h.push(p);
            }
            h.pop();
        }
        h
    }

    #[test]
    fn a_box_masks_exactly_its_projected_silhouette() {
        // An undistorted camera, so the silhouette of a convex box is the hull of its
        // projected corners.
        let model = PinholeCamera::new(320, 240, [300.0, 300.0], [160.0, 120.0], [0.0; 5]).unwrap();
        let camera = CameraMount::new(
            transform_from_xyz_rpy(
                [0.0; 3],
                [-std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2],
            ),
            model,
        )
        .unwrap();
        let pose = transform_from_xyz_rpy([2.0, 0.1, -0.05], [0.2, 0.3, 0.5]);
        let size = [0.3, 0.4, 0.25];
        let object = SceneObject {
            name: "box".into(),
            shape: Shape::Cuboid { size },
            pose,
            reflectivity: 0.5,
            albedo: 0.5,
            label: 7,
            ground_truth: true,
        };
        let scene = Scene {
            objects: vec![object],
            ..Scene::default()
        };
        let mask = render_mask(
            &scene,
            &camera,
            &RayTable::new(camera.model()),
            &Transform::identity(),
        );
        let corners: Vec<(f64, f64)> = (0..8)
            .map(|i| {
                let local = Point::new(
                    if i & 1 == 0 { -0.5 } else { 0.5 } * size[0],
                    if i & 2 == 0 { -0.5 } else { 0.5 } * size[1],
                    if i & 4 == 0 { -0.5 } else { 0.5 } * size[2],
                );
                let uv = camera
                    .model()
                    .project(&camera.t_vehicle_camera().inverse_transform_point(&(pose * local)))
                    .unwrap();
                (uv.x, uv.y)
            })
            .collect();
        let silhouette = hull(corners);
        let (mut both, mut either) = (0usize, 0usize);
        for row in 0..240u32 {
            for col in 0..320u32 {
                let analytic = inside(&silhouette, (f64::from(col), f64::from(row)));
                let rendered = mask.label(Pixel { col, row }) == 7;
                both += usize::from(analytic && rendered);
                either += usize::from(analytic || rendered);
            }
        }
        let iou = both as f64 / either as f64;
        assert!(either > 2000 && iou > 0.99, "IoU {iou} over {either} pixels");
    }
}
