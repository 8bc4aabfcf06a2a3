//! Durable sessions with the real `seamap-server` binary on a temporary data directory:
//! SIGKILL at seeded points of a stream, restart, resume from what the server reports,
//! and the map equals an uninterrupted run's; nothing acknowledged is ever missing.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use seamap_client::SeamapClient;
use seamap_client::ingest::{Pace, StreamOptions};
use seamap_core::formats::snapshot;
use seamap_core::geometry::{Transform, transform_from_xyz_rpy};
use seamap_core::mapping::OccupancyMap;
use seamap_core::rng::SeededRng;
use seamap_core::sensors::SensorData;
use seamap_proto::convert::{sensor_message, transform_to_wire};
use seamap_proto::v1;
use seamap_sim::{PassSettings, Scene, render_pass};
use seamap_tests::{ServerProcess, shipped_rig, shipped_rig_toml};

const SESSION: &str = "dur";

fn t_map_odom2() -> Transform {
    transform_from_xyz_rpy([0.2, 0.1, 0.0], [0.0, 0.0, 0.3])
}

/// A 20 s pass of the demo scene as rov1 and rov2 send it (rov2 from its own odometry
/// frame), rendered once per test binary.
fn passes() -> &'static (Vec<v1::SensorMessage>, Vec<v1::SensorMessage>) {
    static PASSES: OnceLock<(Vec<v1::SensorMessage>, Vec<v1::SensorMessage>)> = OnceLock::new();
    PASSES.get_or_init(|| {
        let settings = PassSettings {
            duration: 20.0,
            ..Default::default()
        };
        let pass = render_pass(&Scene::demo(), &shipped_rig("tank"), &settings).expect("valid pass");
        let rov1 = pass.iter().map(|m| sensor_message("rov1", m)).collect();
        let rov2 = pass
            .iter()
            .map(|m| match m {
                SensorData::Pose { stamp, pose } => sensor_message(
                    "rov2",
                    &SensorData::Pose {
                        stamp: *stamp,
                        pose: t_map_odom2().inverse() * pose,
                    },
                ),
                other => sensor_message("rov2", other),
            })
            .collect();
        (rov1, rov2)
    })
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("seamap-durability-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A configuration that snapshots every 0.3 s and rolls segments over at 4 MiB, so that a
/// kill lands between snapshots, segment roll-overs and segment deletions.
fn config(dir: &Path) -> String {
    let path = dir.join("seamap.toml");
    std::fs::write(
        &path,
        "[storage]\nsnapshot_interval_s = 0.3\nsegment_bytes = 4194304\n",
    )
    .unwrap();
    path.to_str().unwrap().to_owned()
}

fn start(data: &Path, config: &str) -> ServerProcess {
    ServerProcess::start_durable(data, &["--config", config, "--no-zenoh", "--log", "warn"])
}

async fn connect(server: &ServerProcess) -> SeamapClient {
    SeamapClient::connect(&server.grpc_url()).await.unwrap()
}

async fn create(client: &mut SeamapClient, vehicles: usize) {
    client
        .create_session(SESSION, v1::SessionSpec::default())
        .await
        .unwrap();
    let rig = shipped_rig_toml("tank");
    client
        .register_vehicle(SESSION, "rov1", &rig, None)
        .await
        .unwrap();
    if vehicles == 2 {
        let alignment = Some(transform_to_wire(&t_map_odom2()));
        client
            .register_vehicle(SESSION, "rov2", &rig, alignment)
            .await
            .unwrap();
    }
}

fn options(vehicle: &str, resume_after: u64) -> StreamOptions {
    StreamOptions {
        pace: Pace::AsFastAsPossible,
        stream_id: format!("{vehicle}-pass"),
        resume_after,
    }
}

/// How far the server holds each vehicle's stream.
async fn held(client: &mut SeamapClient, vehicle: &str) -> u64 {
    let info = client.get_session(SESSION).await.unwrap();
    info.vehicles
        .iter()
        .filter(|v| v.vehicle_id == vehicle)
        .flat_map(|v| &v.streams)
        .find(|p| p.stream_id == format!("{vehicle}-pass"))
        .map_or(0, |p| p.held_through)
}

/// Closes the session (what the pipelines buffer is mapped) and exports its snapshot.
async fn final_map(client: &mut SeamapClient) -> Vec<u8> {
    client.close_session(SESSION).await.unwrap();
    client
        .export(SESSION, v1::ExportFormat::Snapshot)
        .await
        .unwrap()
        .1
}

/// Streams every vehicle's pass to the end on a fresh durable server.
async fn uninterrupted(name: &str, vehicles: usize) -> Vec<u8> {
    let dir = fresh_dir(name);
    let config = config(&dir);
    let server = start(&dir.join("data"), &config);
    let mut client = connect(&server).await;
    create(&mut client, vehicles).await;
    let (rov1, rov2) = passes();
    let one = client.stream(SESSION, rov1.clone(), options("rov1", 0), |_| {});
    if vehicles == 2 {
        let two = client.stream(SESSION, rov2.clone(), options("rov2", 0), |_| {});
        let (a, b) = tokio::join!(one, two);
        a.unwrap();
        b.unwrap();
    } else {
        one.await.unwrap();
    }
    let map = final_map(&mut client).await;
    drop(server);
    std::fs::remove_dir_all(&dir).unwrap();
    map
}

/// Streams, kills the server once rov1's acknowledgements pass `kill_at`, restarts it on
/// the same directory, resumes every stream from what the server holds, and returns the
/// final map.
async fn killed_and_resumed(name: &str, vehicles: usize, kill_at: u64) -> Vec<u8> {
    let dir = fresh_dir(name);
    let config = config(&dir);
    let data = dir.join("data");
    let mut server = Some(start(&data, &config));
    let mut client = connect(server.as_ref().unwrap()).await;
    create(&mut client, vehicles).await;
    let (rov1, rov2) = passes();
    let (mut acked1, mut acked2) = (0, 0);
    {
        let one = client.stream(SESSION, rov1.clone(), options("rov1", 0), |r| {
            acked1 = acked1.max(r.acked_through);
            if r.acked_through >= kill_at
                && let Some(mut s) = server.take()
            {
                s.kill();
            }
        });
        if vehicles == 2 {
            let two = client.stream(SESSION, rov2.clone(), options("rov2", 0), |r| {
                acked2 = acked2.max(r.acked_through);
            });
            let _ = tokio::join!(one, two);
        } else {
            let _ = one.await;
        }
    }
    assert!(server.is_none(), "{name}: the stream ended before the kill point");

    let server = start(&data, &config);
    let mut client = connect(&server).await;
    let (held1, held2) = (held(&mut client, "rov1").await, held(&mut client, "rov2").await);
    assert!(
        held1 >= acked1 && held2 >= acked2,
        "{name}: acknowledged through {acked1} / {acked2}, the restarted server holds {held1} / {held2}"
    );
    let one = client.stream(SESSION, rov1.clone(), options("rov1", held1), |_| {});
    if vehicles == 2 {
        let two = client.stream(SESSION, rov2.clone(), options("rov2", held2), |_| {});
        let (a, b) = tokio::join!(one, two);
        a.unwrap();
        b.unwrap();
    } else {
        let report = one.await.unwrap();
        assert_eq!(
            report.sent,
            rov1.len() as u64 - held1,
            "{name}: only the rest is sent"
        );
    }
    let map = final_map(&mut client).await;
    drop(server);
    std::fs::remove_dir_all(&dir).unwrap();
    map
}

/// Ten kill points between 10 % and 90 % of the stream, from a fixed seed.
fn kill_points(seed: u64) -> Vec<u64> {
    let n = passes().0.len() as f64;
    let mut rng = SeededRng::new(seed);
    (0..10)
        .map(|_| (n * (0.1 + 0.8 * rng.uniform())) as u64)
        .collect()
}

fn restored(bytes: &[u8]) -> Box<dyn OccupancyMap> {
    snapshot::read(&mut &bytes[..]).unwrap().restore().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_vehicle_killed_at_ten_points_resumes_to_the_same_map_bit_for_bit() {
    let reference = uninterrupted("one-reference", 1).await;
    assert!(
        restored(&reference).state_counts().occupied > 0,
        "the pass maps something"
    );
    for (k, kill_at) in kill_points(11).into_iter().enumerate() {
        let map = killed_and_resumed(&format!("one-{k}"), 1, kill_at).await;
        assert!(
            map == reference,
            "killed after {kill_at} acknowledged items: the map differs from the uninterrupted run's"
        );
    }
}

/// How far one cell's probability may move when two vehicles' keyframes are folded in
/// another order: cells keep η and Λ as f32 (as the reference does), whose sums round
/// differently in another order (about 1e-7 relative each), which the probability turns
/// into up to a few 1e-6 (measured: 0.6–1.8e-6 over these ten kills).
const FOLD_ORDER_TOLERANCE: f64 = 5e-6;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_vehicles_killed_at_ten_points_resume_to_the_same_map() {
    let reference = restored(&uninterrupted("two-reference", 2).await);
    let expected: Vec<_> = {
        let mut v: Vec<_> = reference.known_voxels_unsorted().collect();
        v.sort_by_key(|(k, _)| *k);
        v
    };
    for (k, kill_at) in kill_points(12).into_iter().enumerate() {
        let map = restored(&killed_and_resumed(&format!("two-{k}"), 2, kill_at).await);
        let mut got: Vec<_> = map.known_voxels_unsorted().collect();
        got.sort_by_key(|(k, _)| *k);
        assert_eq!(got.len(), expected.len(), "killed at {kill_at}: known voxels");
        let mut worst: f64 = 0.0;
        let mut states = 0;
        for ((key, a), (key_b, b)) in got.iter().zip(&expected) {
            assert_eq!(key, key_b, "killed at {kill_at}");
            states += usize::from(a.state != b.state);
            worst = worst.max((a.probability - b.probability).abs());
        }
        eprintln!("killed at {kill_at}: {states} states differ, worst probability difference {worst:e}");
        assert_eq!(states, 0, "killed at {kill_at}: voxel states differ");
        assert!(
            worst <= FOLD_ORDER_TOLERANCE,
            "killed at {kill_at}: a probability differs by {worst:e}"
        );
    }
}
