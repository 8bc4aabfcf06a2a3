//! Fusion speed: SOCA-CFAR on one 512 × 500 u8 ping, and one whole fusion step (two such
//! pings and a 960 × 540 mask, 100 elevation samples per close feature; segmentation
//! excluded). Both run on one core. Besides criterion's own estimates, each prints the
//! median of its per-iteration sample times, the figure the targets are stated in.

use std::cell::RefCell;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group};
use seamap::fusion::{Cfar, CfarParams, FrameSet, Fuser, FusionParams};
use seamap::geometry::Transform;
use seamap::sensors::RayTable;
use seamap::sim::{PassSettings, PingFormat, Scene, SimRng, SonarNoise, pass_pose, render_mask, render_ping};

/// Runs `f` under criterion and prints the median time per call over the samples.
fn bench_median<T>(c: &mut Criterion, name: &str, mut f: impl FnMut() -> T) {
    let samples = RefCell::new(Vec::new());
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let start = Instant::now();
            for _ in 0..iters {
                black_box(f());
            }
            let total = start.elapsed();
            samples.borrow_mut().push(total / iters as u32);
            total
        })
    });
    let mut s: Vec<Duration> = samples.into_inner();
    s.sort();
    let median = s[s.len() / 2];
    println!(
        "{name}: median {:.3} ms per call over {} samples",
        median.as_secs_f64() * 1e3,
        s.len()
    );
}

fn fusion(c: &mut Criterion) {
    let rig = seamap::sim::tank_rig();
    let scene = Scene::demo();
    // The start of the demo pass: the busiest frame set (close targets give many Q_s and Q_e points).
    let pose: Transform = pass_pose(&PassSettings::default(), 0.0);
    let mut rng = SimRng::new(1);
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

    let fuser = Fuser::new(rig, FusionParams::tank()).expect("tank parameters");
    let frames = FrameSet {
        horizontal: &h,
        vertical: Some(&v),
        mask: Some(&mask),
    };
    let cloud = fuser.fuse(&frames, &pose).expect("valid frame set");
    println!("fusion step: {:?}", cloud.counts);
    bench_median(c, "fusion_step_2x512x500_960x540", || fuser.fuse(&frames, &pose));
}

criterion_group!(benches, fusion);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
