//! Fusion speed: SOCA-CFAR on one 512 × 500 u8 ping, and one whole fusion step (two such
//! pings and a 960 × 540 mask, 100 elevation samples per close feature; segmentation
//! excluded), and stereo association alone on that step's features. All run on one core. Besides criterion's own estimates, each prints the
//! median of its per-iteration sample times, the figure the targets are stated in.

use criterion::{Criterion, criterion_group};

mod support;
use seamap_core::fusion::{
    Cfar, CfarParams, FrameSet, Fuser, FusionParams, MatchTolerance, ReobservationParams, SonarHistory,
    StereoParams, match_stereo,
};
use seamap_core::geometry::Transform;
use seamap_core::rng::SeededRng;
use seamap_core::sensors::RayTable;
use seamap_sim::{PassSettings, PingFormat, Scene, SonarNoise, pass_pose, render_mask, render_ping};
use support::{bench_median, bench_median_with_setup};

fn fusion(c: &mut Criterion) {
    let rig = seamap_core::preset::tank_rig();
    let scene = Scene::demo();
    // The start of the demo pass: the busiest frame set (close targets give many Q_s and Q_e points).
    let pose: Transform = pass_pose(&PassSettings::default(), 0.0);
    let mut rng = SeededRng::new(1);
    let (format, noise) = (PingFormat::default(), SonarNoise::default());
    let h = render_ping(&scene, &rig.horizontal, &pose, 0.0, format, noise, &mut rng).expect("valid format");
    let v = render_ping(&scene, &rig.vertical, &pose, 0.03, format, noise, &mut rng).expect("valid format");
    let camera = rig.camera.as_ref().expect("tank rig has a camera");
    let mask = render_mask(&scene, camera, &RayTable::new(camera.model()), &pose);

    let cfar = Cfar::new(CfarParams::default()).expect("reference parameters");
    println!(
        "SOCA-CFAR finds {} features in the horizontal ping",
        cfar.detect(&h).len()
    );
    bench_median(c, "soca_cfar_512x500_u8", || cfar.detect(&h));

    // Stereo association alone, on those features (its share of the fusion step).
    let (f_h, f_v) = (cfar.detect(&h), cfar.detect(&v));
    let tolerance = MatchTolerance {
        range: h.range_resolution().max(v.range_resolution()),
        bearing: h.bearing_resolution().max(v.bearing_resolution()),
    };
    let stereo = StereoParams::default();
    bench_median(c, "stereo_match_demo_start", || {
        match_stereo(&f_h, &f_v, &rig.horizontal, &rig.vertical, tolerance, &stereo)
    });

    let fuser = Fuser::new(rig.clone(), FusionParams::tank()).expect("tank parameters");
    let frames = FrameSet {
        horizontal: &h,
        vertical: Some(&v),
        mask: Some(&mask),
    };
    let cloud = fuser.fuse(&frames, &pose).expect("valid frame set");
    println!("fusion step: {:?}", cloud.counts);
    bench_median(c, "fusion_step_2x512x500_960x540", || fuser.fuse(&frames, &pose));

    // The same step with the re-observation test against six keyframes of the pass (half
    // a second apart): pairs it rejects skip refinement.
    let params = FusionParams {
        reobservation: Some(ReobservationParams::default()),
        ..FusionParams::tank()
    };
    let fuser = Fuser::new(rig.clone(), params).expect("tank parameters");
    let mut history = SonarHistory::new();
    for k in 1..=6 {
        let t = 0.5 * f64::from(k);
        let pose_k = pass_pose(&PassSettings::default(), t);
        let h =
            render_ping(&scene, &rig.horizontal, &pose_k, t, format, noise, &mut rng).expect("valid format");
        let v = render_ping(&scene, &rig.vertical, &pose_k, t + 0.03, format, noise, &mut rng)
            .expect("valid format");
        let frames_k = FrameSet {
            horizontal: &h,
            vertical: Some(&v),
            mask: None,
        };
        fuser
            .fuse_after(&frames_k, &pose_k, &mut history)
            .expect("valid frame set");
    }
    let cloud = fuser
        .fuse_after(&frames, &pose, &mut history.clone())
        .expect("valid frame set");
    println!("fusion step after six keyframes: {:?}", cloud.counts);
    bench_median_with_setup(
        c,
        "fusion_step_reobserved_2x512x500_960x540",
        || history.clone(),
        |mut h| fuser.fuse_after(&frames, &pose, &mut h),
    );
}

criterion_group!(benches, fusion);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
