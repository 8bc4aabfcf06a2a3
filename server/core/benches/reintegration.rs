//! Re-integration against integration: moving k = 20 keyframes of a session (each of
//! about 1,500 fused points with the tank sources' noises, on a structure the vehicle
//! circles) to corrected poses, against inserting those 20 keyframes once, in sessions of
//! 100 and 2,000 keyframes. The bound: re-integration at most 2.5× integration,
//! whatever the session holds. The untimed setup clones the map (and the keyframe store)
//! before each call.

use criterion::{Criterion, criterion_group};
use seamap_core::correction::{KeyframeStore, MoveTolerance, NavCorrection, VehicleCloud, reintegrate};
use seamap_core::geometry::{Point, Transform, transform_from_xyz_rpy};
use seamap_core::mapping::{Backend, OccupancyMap, Scan, ScanPoint, new_map};
use seamap_core::rng::SeededRng;

mod support;
use support::bench_median_with_setup;

const MOVED: usize = 20;

/// A keyframe, vehicle frame: a wall patch 1.2–1.8 m to port (the vehicle circles the
/// structure with it on its left), Q_ss / Q_s / Q_e shares and noises.
fn cloud(rng: &mut SeededRng) -> VehicleCloud {
    let sources = [(150, 0.05, 0.005), (600, 1.0, 0.02), (750, 2.0, 0.03)];
    let mut points = Vec::new();
    for (count, noise_var, scatter) in sources {
        for _ in 0..count {
            let p = Point::new(0.6 * rng.uniform() - 0.3, 1.5, 0.8 * rng.uniform() - 0.4);
            let jitter = nalgebra::Vector3::new(rng.normal(), rng.normal(), rng.normal()) * scatter;
            points.push(ScanPoint {
                position: p + jitter,
                noise_var,
            });
        }
    }
    let scan = Scan {
        origin: Point::new(0.1, 0.0, 0.0),
        points,
    };
    VehicleCloud::of_scan(&scan, &Transform::identity())
}

/// Where keyframe i is: on a circle of 2.5 m radius, 5 cm per keyframe, 30 cm deeper
/// each lap.
fn odometry(i: usize) -> (f64, Transform) {
    let step = 0.05 / 2.5;
    let angle = step * i as f64;
    let depth = -0.3 * (angle / std::f64::consts::TAU).floor();
    (
        i as f64 * 0.5,
        transform_from_xyz_rpy(
            [2.5 * angle.cos(), 2.5 * angle.sin(), depth],
            [0.0, 0.0, angle + std::f64::consts::FRAC_PI_2],
        ),
    )
}

fn session(backend: Backend, n: usize) -> (Box<dyn OccupancyMap>, KeyframeStore, Vec<Scan>) {
    let mut rng = SeededRng::new(3);
    let mut map = new_map(backend, "tank").expect("tank preset");
    let mut store = KeyframeStore::new(usize::MAX);
    store.add_vehicle("rov", Transform::identity());
    let mut last = Vec::new();
    for i in 0..n {
        let (stamp, pose) = odometry(i);
        let scan = store.place("rov", stamp, pose, cloud(&mut rng));
        map.insert(&scan).expect("valid scan");
        if i >= n - MOVED {
            last.push(scan);
        }
    }
    (map, store, last)
}

fn reintegration(c: &mut Criterion) {
    println!("rayon threads: {}", rayon::current_num_threads());
    for backend in [Backend::Gpc, Backend::LogOdds] {
        for n in [100, 2000] {
            let (map, store, last) = session(backend, n);
            let name = format!("{backend:?}_{n}_keyframes").to_lowercase();
            println!(
                "{name}: {} keyframes, {} KB of clouds, map {} voxels",
                store.len(),
                store.memory_bytes() / 1024,
                map.known_count()
            );
            bench_median_with_setup(
                c,
                &format!("{name}/integrate_{MOVED}"),
                || map.snapshot().restore().expect("valid"),
                |mut map: Box<dyn OccupancyMap>| {
                    for scan in &last {
                        map.insert(scan).expect("valid scan");
                    }
                    map
                },
            );
            // A loop closure that moves the last 20 keyframes by 3 cm and 0.5°.
            let from = store.keyframe(n - MOVED).stamp;
            let correction = NavCorrection::Alignment {
                from,
                t_map_odom: transform_from_xyz_rpy([0.03, -0.02, 0.0], [0.0, 0.0, 0.5f64.to_radians()]),
            };
            bench_median_with_setup(
                c,
                &format!("{name}/reintegrate_{MOVED}"),
                || {
                    let plan = store
                        .plan("rov", &correction, MoveTolerance::default())
                        .expect("valid");
                    assert_eq!(plan.moves.len(), MOVED);
                    (map.snapshot().restore().expect("valid"), store.clone(), plan)
                },
                |(mut map, mut store, plan)| {
                    reintegrate(map.as_mut(), &mut store, &plan).expect("in range");
                    (map, store)
                },
            );
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = reintegration
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
