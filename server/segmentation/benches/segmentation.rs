//! Segmentation pre- and post-processing without the model: the letterbox tensor of a
//! 960 × 540 frame for a 640 × 640 input, decoding 8400 anchors × (4 + 2 classes + 32)
//! with 160 × 160 prototypes into a 960 × 540 label image with 20 instances, and both for a
//! 640 × 640 frame (the target: ≤ 5 ms). Then, when `ORT_DYLIB_PATH` and
//! `SEAMAP_YOLO_MODEL` name the runtime and a model (`tests/python/make_yolo_seg.py`
//! builds the test model), the whole call through ONNX Runtime. One core; each prints the
//! median per call besides criterion's estimates.

use criterion::{Criterion, criterion_group};

#[path = "../../core/benches/support/mod.rs"]
mod support;
use seamap_core::rng::SeededRng;
use seamap_core::sensors::RgbImage;
use seamap_segmentation::{
    DecodeParams, Letterbox, MASK_COEFFICIENTS, OnnxSettings, OutputLayout, YoloSegModel, decode,
};
use support::bench_median;

fn segmentation(c: &mut Criterion) {
    let mut rng = SeededRng::new(7);
    let frame = RgbImage::new(
        960,
        540,
        (0..960 * 540 * 3)
            .map(|_| (rng.uniform() * 255.0) as u8)
            .collect(),
    )
    .expect("a valid image");
    let letterbox = Letterbox::fit((960, 540), (640, 640));
    bench_median(c, "letterbox_960x540_to_640", || letterbox.tensor(&frame));

    let layout = OutputLayout {
        classes: 2,
        anchors: 8400,
        proto: (160, 160),
    };
    let rows = 4 + layout.classes + MASK_COEFFICIENTS;
    let mut output0: Vec<f32> = (0..rows * layout.anchors)
        .map(|_| 0.2 * rng.uniform() as f32)
        .collect();
    // 20 confident, well separated 64 × 64 boxes on a 5 × 4 grid inside the content area.
    for k in 0..20 {
        let anchor = 400 * k + 17;
        let (cx, cy) = (64.0 + 128.0 * (k % 5) as f32, 204.0 + 80.0 * (k / 5) as f32);
        for (row, v) in [cx, cy, 64.0, 64.0, 0.9, 0.05].into_iter().enumerate() {
            output0[row * layout.anchors + anchor] = v;
        }
    }
    let output1: Vec<f32> = (0..MASK_COEFFICIENTS * 160 * 160)
        .map(|_| rng.uniform() as f32 - 0.45)
        .collect();
    let params = DecodeParams::default();
    let found = decode(&output0, &output1, layout, &letterbox, &params).expect("valid outputs");
    println!("decode finds {} instances", found.instances.len());
    bench_median(c, "decode_8400_anchors_20_instances_960x540", || {
        decode(&output0, &output1, layout, &letterbox, &params)
    });

    let square = RgbImage::new(640, 640, frame.data()[..640 * 640 * 3].to_vec()).expect("a valid image");
    let same = Letterbox::fit((640, 640), (640, 640));
    // The same 20 boxes, now on a frame without padding.
    let found = decode(&output0, &output1, layout, &same, &params).expect("valid outputs");
    println!("decode at 640 × 640 finds {} instances", found.instances.len());
    bench_median(c, "letterbox_and_decode_20_instances_640x640", || {
        let tensor = same.tensor(&square);
        (tensor, decode(&output0, &output1, layout, &same, &params))
    });

    let (Some(library), Some(model)) = (
        std::env::var_os("ORT_DYLIB_PATH"),
        std::env::var_os("SEAMAP_YOLO_MODEL"),
    ) else {
        println!("set ORT_DYLIB_PATH and SEAMAP_YOLO_MODEL to time the whole call through ONNX Runtime");
        return;
    };
    let settings = OnnxSettings {
        runtime_library: Some(library.into()),
        ..OnnxSettings::default()
    };
    let mut model = YoloSegModel::open(std::path::Path::new(&model), &settings).expect("the model opens");
    bench_median(c, "onnx_segment_960x540_test_model", || {
        model.segment(&frame, &params)
    });
}

criterion_group!(benches, segmentation);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
