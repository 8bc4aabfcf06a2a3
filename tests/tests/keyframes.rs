//! Keyframe export: fused clouds written as KFC1 and read back.

use seamap_core::formats::kfc;
use seamap_core::fusion::FusionParams;
use seamap_sim::{PassSettings, Scene, render_pass};
use seamap_tests::{run_pipeline, shipped_rig};

#[test]
fn fused_keyframes_round_trip_through_kfc1() {
    let settings = PassSettings {
        duration: 2.0,
        ..PassSettings::default()
    };
    let messages = render_pass(&Scene::demo(), &shipped_rig("tank"), &settings).unwrap();
    let (clouds, _) = run_pipeline(shipped_rig("tank"), FusionParams::tank(), messages);
    let keyframes: Vec<kfc::Keyframe> = clouds.iter().map(kfc::Keyframe::from).collect();
    let mut bytes = Vec::new();
    kfc::write(&mut bytes, &keyframes).unwrap();
    let points: usize = clouds.iter().map(|c| c.points.len()).sum();
    assert_eq!(bytes.len(), 8 + clouds.len() * 24 + points * 16);
    let back = kfc::read(&mut bytes.as_slice()).unwrap();
    assert_eq!(back, keyframes);
    for (k, c) in back.iter().zip(&clouds) {
        assert_eq!(k.stamp, c.stamp);
        assert_eq!(k.points.len(), c.points.len());
        assert!((f64::from(k.origin[1]) - c.origin.y).abs() < 1e-6);
    }
}
