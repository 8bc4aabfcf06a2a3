//! Camera rendering: the colour image through the water, and instance label images as a
//! perfect segmenter or as a detector looking through the water would give them.

use rayon::prelude::*;

use crate::{RayCaster, Scene};
use seamap_core::geometry::{Point, Transform};
use seamap_core::rng::SeededRng;
use seamap_core::sensors::{CameraMount, LabelImage, Pixel, RayTable, RgbImage};

/// Labels every pixel whose ray first meets a labelled object, for the vehicle at
/// `t_map_vehicle`: what a perfect segmenter would give.
pub fn render_mask(
    scene: &Scene,
    camera: &CameraMount,
    rays: &RayTable,
    t_map_vehicle: &Transform,
) -> LabelImage {
    let (labels, _) = labels_and_depths(scene, &render_hits(scene, camera, rays, t_map_vehicle));
    LabelImage::new(camera.model().width(), camera.model().height(), labels)
        .expect("rendered masks have the camera's size")
}

/// How the camera image is formed (the vehicle's light sits at the camera). Per channel
/// `k` of a pixel whose ray meets a surface at distance `d` with incidence `θ`:
/// `I_k = ρ_k · cos θ · min(1, (d_exposure / d)²) · e^(−2 c d) + tint_k · veil(d)`,
/// Lambertian reflectance `ρ_k = albedo · colour_k` lit by a lamp falling off with the
/// square of distance, attenuated out and back (`c`: the water's attenuation), plus the
/// veiling light the water scatters back ([`Water::veil`](crate::Water::veil), the whole
/// water column's where the ray meets nothing). Then Gaussian sensor noise, a 1/2.2 gamma
/// and 8-bit quantisation. Attenuation is taken equal across channels: the scenes' turbidity
/// is scattering, which is nearly colour-blind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageModel {
    /// Distance the exposure is set for, metres (1.5): nearer surfaces saturate.
    pub exposure_distance_m: f64,
    /// Colour of the light the water scatters back, per channel (0.55, 0.85, 1.0).
    pub water_tint: [f64; 3],
    /// Sensor noise, standard deviation in linear intensity (0.01).
    pub sensor_noise: f64,
}

impl Default for ImageModel {
    fn default() -> Self {
        Self {
            exposure_distance_m: 1.5,
            water_tint: [0.55, 0.85, 1.0],
            sensor_noise: 0.01,
        }
    }
}

/// The camera's colour image for the vehicle at `t_map_vehicle` (see [`ImageModel`]).
pub fn render_image(
    scene: &Scene,
    camera: &CameraMount,
    rays: &RayTable,
    t_map_vehicle: &Transform,
    model: &ImageModel,
    rng: &mut SeededRng,
) -> RgbImage {
    image_from_hits(
        scene,
        camera,
        &render_hits(scene, camera, rays, t_map_vehicle),
        model,
        rng,
    )
}

fn image_from_hits(
    scene: &Scene,
    camera: &CameraMount,
    hits: &[Option<PixelHit>],
    model: &ImageModel,
    rng: &mut SeededRng,
) -> RgbImage {
    let water = &scene.water;
    let unbounded = model.water_tint.map(|t| water.veil(f64::INFINITY) * t);
    // Gamma through a table: linear intensity in 1/4096 steps, finer than 8 bits resolve.
    let gamma: Vec<u8> = (0..4096)
        .map(|i| (255.0 * (f64::from(i) / 4095.0).powf(1.0 / 2.2)).round() as u8)
        .collect();
    let mut data = Vec::with_capacity(3 * hits.len());
    for hit in hits {
        let intensity: [f64; 3] = match hit {
            Some(h) => {
                let object = &scene.objects[h.object];
                let two_way = water.two_way(h.distance);
                let veil = water.veil(h.distance);
                let light = h.cos_incidence * (model.exposure_distance_m / h.distance).powi(2).min(1.0);
                std::array::from_fn(|k| {
                    object.albedo * object.colour[k] * light * two_way + model.water_tint[k] * veil
                })
            }
            None => unbounded,
        };
        for value in intensity {
            let noisy = (value + model.sensor_noise * rng.normal()).clamp(0.0, 1.0);
            data.push(gamma[(noisy * 4095.0).round() as usize]);
        }
    }
    RgbImage::new(camera.model().width(), camera.model().height(), data)
        .expect("rendered images have the camera's size")
}

/// What a camera ray meets first.
#[derive(Debug, Clone, Copy)]
struct PixelHit {
    object: usize,
    /// Metres from the camera.
    distance: f64,
    /// Cosine of the angle between the ray and the surface normal.
    cos_incidence: f64,
}

/// Per pixel, row-major: the first surface its ray meets.
fn render_hits(
    scene: &Scene,
    camera: &CameraMount,
    rays: &RayTable,
    t_map_vehicle: &Transform,
) -> Vec<Option<PixelHit>> {
    let (w, h) = (camera.model().width(), camera.model().height());
    let t_map_camera = t_map_vehicle * camera.t_vehicle_camera();
    let origin = t_map_camera * Point::origin();
    // Rows in parallel; each pixel depends on nothing else, so the image is the same
    // whatever the thread count.
    let caster = &RayCaster::new(scene);
    (0..h)
        .into_par_iter()
        .flat_map_iter(|row| {
            (0..w).map(move |col| {
                let ray = rays.ray(Pixel { col, row })?;
                let dir = (t_map_camera.rotation * ray).normalize();
                caster.first_hit(&origin, &dir).map(|hit| PixelHit {
                    object: hit.object,
                    distance: hit.distance,
                    cos_incidence: (-hit.normal.dot(&dir)).clamp(0.0, 1.0),
                })
            })
        })
        .collect()
}

/// Per pixel: the label of the object its ray meets (0 for none) and that hit's distance,
/// metres (infinite where nothing is hit).
fn labels_and_depths(scene: &Scene, hits: &[Option<PixelHit>]) -> (Vec<u16>, Vec<f32>) {
    hits.iter()
        .map(|hit| {
            hit.map_or((0, f32::INFINITY), |h| {
                (scene.objects[h.object].label, h.distance as f32)
            })
        })
        .unzip()
}

/// What a segmentation network fine-tuned on the scene's objects finds, as a function of
/// how well each object shows through the water (ALGORITHM.md §4 and the paper's
/// detector). Per instance, with the vehicle's light at the camera:
/// object radiance `L = albedo · e^(−2 c d)` (out and back through attenuation `c` over
/// the instance's median distance `d`), veiling light `B` of the water in front of it
/// ([`Water::veil`](crate::Water::veil)), visibility `V = L / (L + B + sensor_noise)`.
/// The instance is found with probability rising linearly from 0 at `V = visibility_lo`
/// to `max_detection` at `visibility_hi`; a found instance's boundary pixels are each
/// flipped with `boundary_noise` probability.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorModel {
    /// Sensor noise floor in radiance units (0.01).
    pub sensor_noise: f64,
    /// Visibility below which nothing is found (0.3).
    pub visibility_lo: f64,
    /// Visibility from which detection is as good as it gets (0.7).
    pub visibility_hi: f64,
    /// Best detection probability: the detector misses now and then (0.97).
    pub max_detection: f64,
    /// Probability that a boundary pixel of a found instance is flipped (0.3).
    pub boundary_noise: f64,
}

impl Default for DetectorModel {
    fn default() -> Self {
        Self {
            sensor_noise: 0.01,
            visibility_lo: 0.3,
            visibility_hi: 0.7,
            max_detection: 0.97,
            boundary_noise: 0.3,
        }
    }
}

/// The masks a detector gives for the vehicle at `t_map_vehicle` (see [`DetectorModel`]).
pub fn render_detections(
    scene: &Scene,
    camera: &CameraMount,
    rays: &RayTable,
    t_map_vehicle: &Transform,
    model: &DetectorModel,
    rng: &mut SeededRng,
) -> LabelImage {
    detections_from_hits(
        scene,
        camera,
        &render_hits(scene, camera, rays, t_map_vehicle),
        model,
        rng,
    )
}

/// One exposure: the detector's masks and, when `image` is given, the colour image, from
/// one set of rays. Each takes its own random stream, so asking for the image never
/// changes the masks.
pub fn render_camera_frame(
    scene: &Scene,
    camera: &CameraMount,
    rays: &RayTable,
    t_map_vehicle: &Transform,
    detector: (&DetectorModel, &mut SeededRng),
    image: Option<(&ImageModel, &mut SeededRng)>,
) -> (LabelImage, Option<RgbImage>) {
    let hits = render_hits(scene, camera, rays, t_map_vehicle);
    let mask = detections_from_hits(scene, camera, &hits, detector.0, detector.1);
    let image = image.map(|(model, rng)| image_from_hits(scene, camera, &hits, model, rng));
    (mask, image)
}

fn detections_from_hits(
    scene: &Scene,
    camera: &CameraMount,
    hits: &[Option<PixelHit>],
    model: &DetectorModel,
    rng: &mut SeededRng,
) -> LabelImage {
    let (w, h) = (camera.model().width() as usize, camera.model().height() as usize);
    let (mut labels, depth) = labels_and_depths(scene, hits);
    // Instances in label order, so the random draws never depend on hash order.
    let mut instances: std::collections::BTreeMap<u16, Vec<f32>> = std::collections::BTreeMap::new();
    for (l, d) in labels.iter().zip(&depth) {
        if *l != 0 {
            instances.entry(*l).or_default().push(*d);
        }
    }
    let mut found = std::collections::BTreeSet::new();
    for (label, mut d) in instances {
        d.sort_by(f32::total_cmp);
        let distance = f64::from(d[d.len() / 2]);
        let albedo = scene
            .objects
            .iter()
            .find(|o| o.label == label)
            .map_or(0.0, |o| o.albedo);
        let radiance = albedo * scene.water.two_way(distance);
        let veil = scene.water.veil(distance);
        let visibility = radiance / (radiance + veil + model.sensor_noise);
        let ramp = ((visibility - model.visibility_lo) / (model.visibility_hi - model.visibility_lo))
            .clamp(0.0, 1.0);
        if rng.uniform() < ramp * model.max_detection {
            found.insert(label);
        }
    }
    // Boundary pixels of found instances (a 4-neighbour with another label) flip: to the
    // neighbour's label or away from it, as a network's mask edges wobble.
    let original = labels.clone();
    for y in 0..h {
        for x in 0..w {
            let here = original[y * w + x];
            let neighbours = [
                (x.wrapping_sub(1), y),
                (x + 1, y),
                (x, y.wrapping_sub(1)),
                (x, y + 1),
            ];
            let other = neighbours
                .iter()
                .filter(|(nx, ny)| *nx < w && *ny < h)
                .map(|(nx, ny)| original[ny * w + nx])
                .find(|l| *l != here);
            if let Some(other) = other
                && (found.contains(&here) || found.contains(&other))
                && rng.uniform() < model.boundary_noise
            {
                labels[y * w + x] = other;
            }
        }
    }
    for l in &mut labels {
        if !found.contains(l) {
            *l = 0;
        }
    }
    LabelImage::new(w as u32, h as u32, labels).expect("rendered masks have the camera's size")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{SceneObject, Shape, Water};
    use seamap_core::geometry::{box_corners, transform_from_xyz_rpy};
    use seamap_core::sensors::PinholeCamera;

    /// Petzold's turbid harbour water (c = 2.19, b = 1.82 /m, 2 % of it backwards), at c = 2.
    const HARBOUR: Water = Water {
        attenuation_per_m: 2.0,
        backscattering_per_m: 0.033,
    };

    #[test]
    fn the_veil_is_single_scattering_of_the_lamp_out_and_back() {
        let w = HARBOUR;
        // b_b / 4c for unbounded water, approached within 2c·d attenuation lengths.
        assert!((w.veil(f64::INFINITY) - 0.033 / 8.0).abs() < 1e-15);
        assert!((w.veil(1.0) - 0.033 / 8.0 * (1.0 - (-4.0f64).exp())).abs() < 1e-15);
        assert!(w.veil(0.1) < w.veil(0.5) && w.veil(0.5) < w.veil(f64::INFINITY));
        // Without attenuation each metre adds b_b / 2.
        let clear = Water {
            attenuation_per_m: 0.0,
            backscattering_per_m: 0.0,
        };
        assert_eq!(clear.veil(3.0), 0.0);
        assert_eq!(clear.veil(f64::INFINITY), 0.0);
        let thin = Water {
            attenuation_per_m: 1e-12,
            backscattering_per_m: 1e-12,
        };
        assert!((thin.veil(2.0) - 1e-12).abs() < 1e-20);
        assert!((HARBOUR.two_way(0.5) - (-2.0f64).exp()).abs() < 1e-15);
    }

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
            colour: [1.0; 3],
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
        let half = Point::from(size).coords * 0.5;
        let corners: Vec<(f64, f64)> = box_corners(&Point::from(-half), &Point::from(half))
            .into_iter()
            .map(|local| {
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

    #[test]
    fn the_detector_finds_targets_in_clear_water_and_loses_them_in_murk() {
        let rig = seamap_core::preset::tank_rig();
        let camera = rig.camera.as_ref().unwrap();
        let rays = RayTable::new(camera.model());
        let mut scene = Scene::demo();
        let count = |scene: &Scene, seed| {
            let mut rng = SeededRng::new(seed);
            (0..20)
                .map(|_| {
                    let m = render_detections(
                        scene,
                        camera,
                        &rays,
                        &Transform::identity(),
                        &DetectorModel::default(),
                        &mut rng,
                    );
                    let labels: std::collections::BTreeSet<u16> =
                        m.labels().iter().copied().filter(|l| *l != 0).collect();
                    labels.len()
                })
                .sum::<usize>()
        };
        // Clear tank water: three balls at 1.6–2.6 m, found nearly every time.
        let clear = count(&scene, 1);
        assert!(clear >= 55, "{clear} of 60 detections");
        // Turbid harbour water (c = 2 /m): at 1.6–2.6 m the balls' light is dimmed 600-fold
        // or more, far below the sensor's floor, and nothing shows.
        scene.water = HARBOUR;
        assert_eq!(count(&scene, 1), 0);
        // The same water with the vehicle 1 m further in: the nearest ball, 0.6 m from the
        // camera, is found most of the time; the second (1.05 m) seldom, the third (1.4 m)
        // never.
        let nearer = Transform::translation(1.0, 0.0, 0.0);
        let mut rng = SeededRng::new(2);
        let mut found = [0; 4];
        for _ in 0..20 {
            let m = render_detections(
                &scene,
                camera,
                &rays,
                &nearer,
                &DetectorModel::default(),
                &mut rng,
            );
            let labels: std::collections::BTreeSet<u16> = m.labels().iter().copied().collect();
            for l in labels {
                found[usize::from(l)] += 1;
            }
        }
        assert!(
            found[1] >= 12 && found[2] <= 5 && found[3] == 0,
            "found of 20: {found:?}"
        );
        // Boundary noise keeps a found mask close to the truth.
        scene.water = Water::default();
        let truth = render_mask(&scene, camera, &rays, &Transform::identity());
        let noisy = render_detections(
            &scene,
            camera,
            &rays,
            &Transform::identity(),
            &DetectorModel {
                max_detection: 1.0,
                ..DetectorModel::default()
            },
            &mut SeededRng::new(3),
        );
        let (mut both, mut either) = (0, 0);
        for (a, b) in truth.labels().iter().zip(noisy.labels()) {
            both += usize::from(*a != 0 && a == b);
            either += usize::from(*a != 0 || *b != 0);
        }
        let iou = both as f64 / either as f64;
        assert!(iou > 0.9 && iou < 1.0, "IoU {iou}");
    }
    #[test]
    fn a_red_target_shows_red_in_clear_water_and_fades_into_the_veil_in_murk() {
        let rig = seamap_core::preset::tank_rig();
        let camera = rig.camera.as_ref().unwrap();
        let rays = RayTable::new(camera.model());
        let mut scene = Scene::demo();
        for o in &mut scene.objects {
            o.colour = [1.0, 0.1, 0.1];
        }
        let pose = Transform::identity();
        let mask = render_mask(&scene, camera, &rays, &pose);
        // Mean colour over the targets' pixels and over the rest.
        let means = |img: &RgbImage| {
            let (mut on, mut off) = (([0.0f64; 3], 0.0f64), ([0.0f64; 3], 0.0f64));
            for row in 0..img.height() {
                for col in 0..img.width() {
                    let acc = if mask.label(Pixel { col, row }) != 0 {
                        &mut on
                    } else {
                        &mut off
                    };
                    for (k, v) in img.pixel(col, row).iter().enumerate() {
                        acc.0[k] += f64::from(*v);
                    }
                    acc.1 += 1.0;
                }
            }
            (on.0.map(|v| v / on.1), off.0.map(|v| v / off.1))
        };
        let render = |scene: &Scene| {
            render_image(
                scene,
                camera,
                &rays,
                &pose,
                &ImageModel::default(),
                &mut SeededRng::new(1),
            )
        };
        let clear = render(&scene);
        assert_eq!(clear, render(&scene), "same seed, same bytes");
        let (target, rest) = means(&clear);
        assert!(
            target[0] > 2.0 * target[1] && target[0] > 2.0 * target[2],
            "{target:?}"
        );
        assert!(target[0] > rest[0] + 60.0, "target {target:?}, rest {rest:?}");
        // Turbid water: the targets' red is gone into the veil and the sensor's noise.
        scene.water = HARBOUR;
        let murky = render(&scene);
        let (target, rest) = means(&murky);
        for k in 0..3 {
            assert!(
                (target[k] - rest[k]).abs() < 15.0,
                "target {target:?}, rest {rest:?}"
            );
        }
    }
}
