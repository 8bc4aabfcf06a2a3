//! Navigation corrections with the real `seamap-server` binary: a drifting pass, its loop
//! closure over gRPC and a map → odom over HTTP, the server killed with SIGKILL while it applies the
//! loop closure, restarted — the map equals the one a server builds that had the same
//! corrections before the data (every keyframe placed where they put it), cell for cell.

use std::path::PathBuf;
use std::time::Duration;

use seamap_client::SeamapClient;
use seamap_client::ingest::{Pace, StreamOptions};
use seamap_core::formats::snapshot;
use seamap_core::geometry::transform_from_xyz_rpy;
use seamap_core::mapping::MapSnapshot;
use seamap_core::sensors::SensorData;
use seamap_proto::convert::{sensor_message, transform_to_wire};
use seamap_proto::v1;
use seamap_sim::{PassSettings, Scene, render_pass};
use seamap_tests::{ServerProcess, http_json, shipped_rig, shipped_rig_toml};

const SESSION: &str = "loop";

/// A 15 s pass of the demo scene, its poses drifting as dead reckoning does (1 cm/s
/// sideways, 0.2°/s of heading), and the true trajectory a loop closure recovers.
fn drifting_pass() -> (Vec<v1::SensorMessage>, Vec<v1::StampedTransform>) {
    let settings = PassSettings {
        duration: 15.0,
        ..Default::default()
    };
    let pass = render_pass(&Scene::demo(), &shipped_rig("tank"), &settings).expect("valid pass");
    let t0 = pass[0].stamp();
    let mut truth = Vec::new();
    let sent = pass
        .iter()
        .map(|item| match item {
            SensorData::Pose { stamp, pose } => {
                truth.push(v1::StampedTransform {
                    stamp_s: *stamp,
                    pose: Some(transform_to_wire(pose)),
                });
                let dt = stamp - t0;
                let drift =
                    transform_from_xyz_rpy([0.0, 0.01 * dt, 0.0], [0.0, 0.0, 0.2f64.to_radians() * dt]);
                sensor_message(
                    "rov1",
                    &SensorData::Pose {
                        stamp: *stamp,
                        pose: drift * pose,
                    },
                )
            }
            other => sensor_message("rov1", other),
        })
        .collect();
    (sent, truth)
}

fn loop_closure(truth: &[v1::StampedTransform]) -> v1::NavigationCorrection {
    v1::NavigationCorrection {
        vehicle_id: "rov1".into(),
        correction: Some(v1::navigation_correction::Correction::Trajectory(
            v1::CorrectedTrajectory {
                poses: truth.to_vec(),
            },
        )),
    }
}

/// A localisation node's map → odom from 10 s on.
fn map_to_odom() -> v1::NavigationCorrection {
    v1::NavigationCorrection {
        vehicle_id: "rov1".into(),
        correction: Some(v1::navigation_correction::Correction::Alignment(
            v1::OdomAlignment {
                from_s: Some(10.0),
                t_map_odom: Some(transform_to_wire(&transform_from_xyz_rpy(
                    [0.02, -0.03, 0.0],
                    [0.0, 0.0, 0.01],
                ))),
            },
        )),
    }
}

fn data_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("seamap-corrections-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn start(dir: &std::path::Path) -> ServerProcess {
    ServerProcess::start_durable(dir, &["--no-zenoh", "--log", "warn"])
}

async fn create(client: &mut SeamapClient) {
    client
        .create_session(SESSION, v1::SessionSpec::default())
        .await
        .unwrap();
    client
        .register_vehicle(SESSION, "rov1", &shipped_rig_toml("tank"), None)
        .await
        .unwrap();
}

async fn stream(client: &mut SeamapClient, items: &[v1::SensorMessage], resume_after: u64) {
    let options = StreamOptions {
        pace: Pace::AsFastAsPossible,
        stream_id: "rov1-pass".into(),
        resume_after,
    };
    client
        .stream(SESSION, items.to_vec(), options, |_| {})
        .await
        .unwrap();
}

/// The map's cells after the session is closed (its version left out: it counts the
/// changes that led to the map, which differ).
async fn final_cells(client: &mut SeamapClient) -> String {
    client.close_session(SESSION).await.unwrap();
    let (_, bytes) = client.export(SESSION, v1::ExportFormat::Snapshot).await.unwrap();
    match snapshot::read(&mut bytes.as_slice()).unwrap() {
        MapSnapshot::Gp { cells, .. } => format!("{cells:?}"),
        MapSnapshot::LogOdds { cells, .. } => format!("{cells:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_loop_closure_killed_while_it_is_applied_comes_back_to_the_from_scratch_map() {
    let (sent, truth) = drifting_pass();

    // From scratch: the corrections first, so every keyframe is placed where they say.
    let dir = data_dir("scratch");
    let server = start(&dir);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    create(&mut client).await;
    for correction in [loop_closure(&truth), map_to_odom()] {
        let answer = client.correct_navigation(SESSION, correction).await.unwrap();
        assert_eq!(answer.moved, 0, "nothing is mapped yet");
    }
    stream(&mut client, &sent, 0).await;
    let info = client.get_session(SESSION).await.unwrap();
    let scratch = final_cells(&mut client).await;
    drop(server);
    let keyframes: u64 = info
        .vehicles
        .iter()
        .filter_map(|v| v.counters.as_ref())
        .map(|c| c.keyframes)
        .sum();
    assert!(keyframes > 20, "{keyframes} keyframes");

    // Drifting, then corrected after the fact, killed while the loop closure is applied.
    let dir_killed = data_dir("killed");
    let mut server = start(&dir_killed);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    create(&mut client).await;
    stream(&mut client, &sent, 0).await;
    let drifting = client.statistics(SESSION).await.unwrap();
    let mut correcting = client.clone();
    let request =
        tokio::spawn(async move { correcting.correct_navigation(SESSION, loop_closure(&truth)).await });
    tokio::time::sleep(Duration::from_millis(300)).await;
    server.kill();
    assert!(
        request.await.unwrap().is_err(),
        "the kill came before the loop closure was applied and answered"
    );

    let server = start(&dir_killed);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    // Applied (it was logged before the kill) or not at all: sent again, it moves every
    // keyframe or none.
    let (_, truth) = drifting_pass();
    let again = client
        .correct_navigation(SESSION, loop_closure(&truth))
        .await
        .unwrap();
    assert!(
        again.moved == 0 || again.moved >= keyframes / 2,
        "a loop closure half applied: {again:?} of {keyframes} keyframes"
    );
    eprintln!(
        "after the restart the loop closure moved {} keyframes (0: it had been logged before the kill); map version {} → {}",
        again.moved, drifting.map_version, again.map_version
    );
    stream(&mut client, &sent, sent.len() as u64).await;
    // map → odom over HTTP this time; first a request with both kinds, refused.
    let Some(v1::navigation_correction::Correction::Alignment(shift)) = map_to_odom().correction else {
        unreachable!()
    };
    let t = shift.t_map_odom.unwrap();
    let alignment = format!(
        r#"{{"from_s": {}, "xyz": [{}, {}, {}], "wxyz": [{}, {}, {}, {}]}}"#,
        shift.from_s.unwrap(),
        t.x,
        t.y,
        t.z,
        t.qw,
        t.qx,
        t.qy,
        t.qz
    );
    let path = format!("/v1/sessions/{SESSION}/correct");
    let both = format!(r#"{{"vehicle_id": "rov1", "alignment": {alignment}, "trajectory": []}}"#);
    let (status, body) = seamap_client::http::request(server.http, "POST", &path, &both).unwrap();
    let body = String::from_utf8_lossy(&body);
    assert!(
        status == 400 && body.contains("exactly one of trajectory and alignment"),
        "{status} {body}"
    );
    let answer = http_json(
        &server,
        "POST",
        &path,
        &format!(r#"{{"vehicle_id": "rov1", "alignment": {alignment}}}"#),
    );
    assert!(
        answer["moved"].as_u64().unwrap() > 0,
        "map → odom moves the keyframes after 10 s: {answer}"
    );
    let corrected = final_cells(&mut client).await;
    drop(server);
    assert!(
        corrected == scratch,
        "the corrected map is not the from-scratch one"
    );
    for dir in [dir, dir_killed] {
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
