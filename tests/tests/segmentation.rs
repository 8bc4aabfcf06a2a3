//! Server-side segmentation through the real ONNX Runtime (loaded at run time) with the
//! test YOLO-seg models: masks on simulated frames of several aspect ratios match the
//! simulator's ground truth, empty frames give nothing, a wrong model is refused.

use seamap_core::geometry::{Point, Transform};
use seamap_core::rng::SeededRng;
use seamap_core::sensors::{CameraMount, LabelImage, PinholeCamera, RayTable};
use seamap_segmentation::{DecodeParams, Segmenter, SegmenterError, YoloSegModel};
use seamap_sim::{ImageModel, Scene, SceneObject, Water, render_image, render_mask};
use seamap_tests::{onnx_settings, shipped_rig, test_models};

/// A red ball (label 1) and a blue ball (label 2) 1.5 m in front of the camera.
fn scene(objects: bool) -> Scene {
    let ball = |y: f64, colour: [f64; 3], label| SceneObject {
        albedo: 0.8,
        colour,
        ..SceneObject::sphere(Point::new(1.5, y, -0.15), 0.14, 0.9, label)
    };
    Scene {
        objects: if objects {
            vec![ball(-0.4, [0.9, 0.1, 0.1], 1), ball(0.15, [0.1, 0.15, 0.9], 2)]
        } else {
            Vec::new()
        },
        water: Water::default(),
        scored_box: None,
    }
}

/// The tank rig's camera mount with another image size (same field of view across).
fn camera(width: u32, height: u32) -> CameraMount {
    let rig = shipped_rig("tank");
    let mount = rig.camera.expect("the tank rig has a camera");
    let f = 560.0 * f64::from(width) / 960.0;
    let model = PinholeCamera::new(
        width,
        height,
        [f, f],
        [f64::from(width) / 2.0, f64::from(height) / 2.0],
        [-0.12, 0.05, 0.0005, -0.0003, 0.0],
    )
    .unwrap();
    CameraMount::new(*mount.t_vehicle_camera(), model).unwrap()
}

fn iou(found: &LabelImage, label: u16, truth: &LabelImage, truth_label: u16) -> f64 {
    let (mut both, mut either) = (0usize, 0usize);
    for (a, b) in found.labels().iter().zip(truth.labels()) {
        let (a, b) = (*a == label, *b == truth_label);
        both += usize::from(a && b);
        either += usize::from(a || b);
    }
    both as f64 / either.max(1) as f64
}

#[test]
fn masks_match_the_ground_truth_on_frames_of_several_aspect_ratios() {
    let settings = onnx_settings();
    let models = test_models();
    for model_file in ["yolo-seg-fixed.onnx", "yolo-seg-dynamic.onnx"] {
        let mut model = YoloSegModel::open(&models.join(model_file), &settings).unwrap();
        assert_eq!(model.info().names, ["red", "blue"]);
        for (w, h) in [(960, 540), (640, 480), (480, 640)] {
            let camera = camera(w, h);
            let rays = RayTable::new(camera.model());
            let scene = scene(true);
            let image = render_image(
                &scene,
                &camera,
                &rays,
                &Transform::identity(),
                &ImageModel::default(),
                &mut SeededRng::new(7),
            );
            let truth = render_mask(&scene, &camera, &rays, &Transform::identity());
            let found = model.segment(&image, &DecodeParams::default()).unwrap();
            let what = format!("{model_file} at {w} × {h}");
            assert_eq!(found.instances.len(), 2, "{what}: {:?}", found.instances);
            for (class, truth_label) in [(0, 1), (1, 2)] {
                let instance = found.instances.iter().find(|i| i.class == class).unwrap();
                let score = iou(&found.labels, instance.label, &truth, truth_label);
                println!("{what}: class {class} IoU {score:.3}, box {:?}", instance.bbox);
                assert!(score >= 0.85, "{what}: class {class} IoU {score:.3}");
            }
        }
    }
}

#[test]
fn an_empty_frame_gives_no_instances_and_a_class_filter_keeps_its_class() {
    let settings = onnx_settings();
    let path = test_models().join("yolo-seg-dynamic.onnx");
    let camera = camera(960, 540);
    let rays = RayTable::new(camera.model());
    let render = |objects| {
        render_image(
            &scene(objects),
            &camera,
            &rays,
            &Transform::identity(),
            &ImageModel::default(),
            &mut SeededRng::new(3),
        )
    };
    let segmenter = Segmenter::open(&path, &settings, &[]).unwrap();
    let empty = segmenter.segment(render(false)).unwrap();
    assert!(empty.instances.is_empty(), "{:?}", empty.instances);
    assert!(empty.labels.labels().iter().all(|l| *l == 0));
    let blue_only = Segmenter::open(&path, &settings, &["blue".to_owned()]).unwrap();
    let found = blue_only.segment(render(true)).unwrap();
    assert_eq!(found.instances.len(), 1);
    assert_eq!(found.instances[0].class, 1);
    let unknown = Segmenter::open(&path, &settings, &["piling".to_owned()]).unwrap_err();
    assert!(unknown.to_string().contains("\"piling\""), "{unknown}");
}

#[test]
fn a_model_with_the_wrong_outputs_is_refused_with_the_mismatch_named() {
    let settings = onnx_settings();
    let models = test_models();
    let error = YoloSegModel::open(&models.join("yolo-seg-bad-protos.onnx"), &settings).unwrap_err();
    assert!(
        error.reason.contains("output0 has shape") && error.reason.contains("expected 4 + 2 classes + 32"),
        "{error}"
    );
    // The PyPI wheel is a CPU build: asking it for CUDA is an error that says so, not a
    // silent fallback.
    let cuda = seamap_segmentation::OnnxSettings {
        execution_provider: seamap_segmentation::ExecutionProvider::Cuda,
        ..settings.clone()
    };
    let error = YoloSegModel::open(&models.join("yolo-seg-fixed.onnx"), &cuda).unwrap_err();
    assert!(error.reason.starts_with("CUDA execution provider"), "{error}");
    let missing = Segmenter::open(&models.join("nope.onnx"), &settings, &[]).unwrap_err();
    assert!(matches!(missing, SegmenterError::Model(_)), "{missing}");
    assert!(missing.to_string().contains("no such file"), "{missing}");
}
