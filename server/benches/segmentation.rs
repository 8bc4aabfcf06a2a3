//! Segmentation pre- and post-processing without the model: the letterbox tensor of a
//! 960 × 540 frame for a 640 × 640 input, and decoding 8400 anchors × (4 + 2 classes + 32)
//! with 160 × 160 prototypes into a 960 × 540 label image with 20 instances. One core;
//! each prints the median per call besides criterion's estimates.

use criterion::{Criterion, criterion_group};

mod support;
use seamap::segmentation::{DecodeParams, Letterbox, MASK_COEFFICIENTS, OutputLayout, decode};
use seamap::sensors::RgbImage;
use seamap::sim::SimRng;
use support::bench_median;

fn segmentation(c: &mut Criterion) {
    let mut rng = SimRng::new(7);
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
}

criterion_group!(benches, segmentation);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
