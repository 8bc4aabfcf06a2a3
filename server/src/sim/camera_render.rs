//! Camera rendering: the instance label image a perfect segmenter would give.

use crate::geometry::{Point, Transform};
use crate::sensors::{CameraMount, LabelImage, Pixel, RayTable};
use crate::sim::Scene;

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
    let mut labels = vec![0u16; w as usize * h as usize];
    for row in 0..h {
        for col in 0..w {
            let Some(ray) = rays.ray(Pixel { col, row }) else {
                continue;
            };
            let dir = (t_map_camera.rotation * ray).normalize();
            if let Some(hit) = scene.first_hit(&origin, &dir) {
                labels[row as usize * w as usize + col as usize] = scene.objects[hit.object].label;
            }
        }
    }
    LabelImage::new(w, h, labels).expect("rendered masks have the camera's size")
}
