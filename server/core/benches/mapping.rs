//! Mapping speed on one keyframe of about 6,000 fused points — 10 % stereo, 40 %
//! sonar-to-image, 50 % image expansion, each with its source's noise and scatter — on a
//! pole and a disk 1.5–2.5 m ahead, 2.5 cm voxels, the reference tank parameters.
//! Inserts go into a map that already holds five such keyframes (the clone that restores
//! it before each call is not timed). Also a 100,000-point occupancy query.

use criterion::{Criterion, criterion_group};
use seamap_core::formats::kfc;
use seamap_core::geometry::Point;
use seamap_core::mapping::{Backend, OccupancyMap, Scan, ScanPoint, new_map, occupancy_at};
use seamap_core::rng::SeededRng;

mod support;
use support::{bench_median, bench_median_with_setup};

/// Points on the visible faces of a pole (radius 5 cm at x = 2.2 m) and a disk (radius
/// 25 cm facing the vehicle at x = 1.6 m), seen from `origin`.
fn keyframe(rng: &mut SeededRng, origin: Point) -> Scan {
    let surface = |rng: &mut SeededRng| {
        if rng.uniform() < 0.5 {
            let a = std::f64::consts::PI * (0.5 + rng.uniform());
            Point::new(2.2 + 0.05 * a.cos(), 0.05 * a.sin(), -0.6 + 1.2 * rng.uniform())
        } else {
            let (r, a) = (0.25 * rng.uniform().sqrt(), std::f64::consts::TAU * rng.uniform());
            Point::new(1.6, 0.3 + r * a.cos(), 0.1 + r * a.sin())
        }
    };
    // (share, noise variance 1/α, scatter in metres) of Q_ss, Q_s, Q_e (tank α: 20, 1, 0.5).
    let sources = [(600, 0.05, 0.005), (2400, 1.0, 0.02), (3000, 2.0, 0.03)];
    let mut points = Vec::new();
    for (count, noise_var, scatter) in sources {
        for _ in 0..count {
            let p = surface(rng);
            let jitter = nalgebra::Vector3::new(rng.normal(), rng.normal(), rng.normal()) * scatter;
            points.push(ScanPoint {
                position: p + jitter,
                noise_var,
            });
        }
    }
    Scan { origin, points }
}

fn mapping(c: &mut Criterion) {
    let mut rng = SeededRng::new(7);
    let scans: Vec<Scan> = (0..6)
        .map(|k| keyframe(&mut rng, Point::new(0.0, -0.1 + 0.04 * f64::from(k), 0.0)))
        .collect();
    println!(
        "keyframe: {} points; rayon threads: {}",
        scans[5].points.len(),
        rayon::current_num_threads()
    );
    // The same keyframes as KFC1, so that other mappers can be timed on them
    // (`tests/octomap/compare.sh FILE`).
    if let Some(path) = std::env::var_os("SEAMAP_BENCH_KFC") {
        let keyframes: Vec<kfc::Keyframe> = scans
            .iter()
            .enumerate()
            .map(|(k, s)| kfc::Keyframe::from_scan(k as f64, s))
            .collect();
        kfc::write(
            &mut std::fs::File::create(&path).expect("writable SEAMAP_BENCH_KFC"),
            &keyframes,
        )
        .expect("written");
    }
    for (backend, name) in [
        (Backend::Gpc, "gpc_insert_6000_points"),
        (Backend::LogOdds, "logodds_insert_6000_points"),
    ] {
        let mut warm = new_map(backend, "tank").expect("tank preset");
        for scan in &scans[..5] {
            warm.insert(scan).expect("valid scan");
        }
        let report = warm
            .as_ref()
            .snapshot()
            .restore()
            .expect("valid")
            .insert(&scans[5])
            .expect("valid scan");
        println!(
            "{name}: {} training samples, {} voxels changed",
            report.samples,
            report.changed.len()
        );
        bench_median_with_setup(
            c,
            name,
            || warm.snapshot().restore().expect("valid"),
            |mut map: Box<dyn OccupancyMap>| map.insert(&scans[5]),
        );
    }
    let mut map = new_map(Backend::Gpc, "tank").expect("tank preset");
    for scan in &scans {
        map.insert(scan).expect("valid scan");
    }
    let queries: Vec<Point> = (0..100_000)
        .map(|_| {
            Point::new(
                1.0 + 1.5 * rng.uniform(),
                -0.5 + rng.uniform(),
                -0.7 + 1.4 * rng.uniform(),
            )
        })
        .collect();
    bench_median(c, "occupancy_batch_100000_points", || {
        occupancy_at(map.as_ref(), &queries)
    });
}

criterion_group!(benches, mapping);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
