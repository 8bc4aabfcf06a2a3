//! The service core in process: sessions, vehicles, bounded ingest, refusals, deltas.

use std::collections::BTreeMap;

use seamap_core::correction::KeyframeStore;
use seamap_core::geometry::{Transform, transform_from_xyz_rpy};
use seamap_core::mapping::{
    Backend, OccupancyMap, StateFilter, VoxelKey, VoxelState, new_map, voxels_sorted,
};
use seamap_core::sensors::{LabelImage, SensorData, SonarRole};
use seamap_core::session_data::{RefusalReason, SessionSpec};
use seamap_core::vehicle::MapInput;
use seamap_server::auth::Caller;
use seamap_server::session::ItemOrigin;
use seamap_server::session::{ItemOutcome, ItemTicket, ServiceSettings, SessionRegistry};
use seamap_sim::{PassSettings, Scene, render_pass};
use seamap_tests::{run_pipeline, shipped_rig, shipped_rig_toml};
use tokio::sync::mpsc;

fn demo_pass(seconds: f64) -> Vec<SensorData> {
    let settings = PassSettings {
        duration: seconds,
        ..Default::default()
    };
    render_pass(&Scene::demo(), &shipped_rig("tank"), &settings).expect("valid pass")
}

fn settings() -> ServiceSettings {
    let mut settings = ServiceSettings::default();
    // Small queues, so the test exercises waiting senders.
    settings.ingest.vehicle_queue = 4;
    settings.ingest.map_queue = 2;
    settings
}

/// Every voxel with data: key → (probability, state).
fn cells(map: &dyn OccupancyMap) -> BTreeMap<VoxelKey, (f64, VoxelState)> {
    voxels_sorted(map, StateFilter::ALL)
        .into_iter()
        .map(|(k, e)| (k, (e.probability, e.state)))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_vehicle_through_a_session_maps_exactly_what_the_offline_pipeline_maps() {
    let messages = demo_pass(4.0);
    let (clouds, _) = run_pipeline(
        shipped_rig("tank"),
        seamap_core::fusion::FusionParams::tank(),
        messages.clone(),
    );
    // Offline as the session maps: each keyframe kept in the vehicle frame and placed by
    // the vehicle's (registration) alignment.
    let mut offline = new_map(Backend::Gpc, "tank").unwrap();
    let mut store = KeyframeStore::new(usize::MAX);
    store.add_vehicle("rov1", Transform::identity());
    for cloud in &clouds {
        let (stamp, odom_pose, points) =
            MapInput::Keyframe(cloud.clone()).into_keyframe_parts(&Transform::identity());
        offline
            .insert(&store.place("rov1", stamp, odom_pose, points))
            .unwrap();
    }

    let registry = SessionRegistry::new(settings());
    let session = registry.create(Some("tank-1"), SessionSpec::default()).unwrap();
    session
        .register_vehicle("rov1", &shipped_rig_toml("tank"), Transform::identity(), "")
        .await
        .unwrap();
    for message in messages {
        session
            .submit("rov1", message, ItemOrigin::default(), None)
            .await
            .unwrap();
    }
    session.close().await.unwrap();

    let summary = session.summary().await;
    assert_eq!(summary.vehicles[0].keyframes, clouds.len() as u64);
    assert_eq!(summary.map.version, clouds.len() as u64);
    let online = session.read(cells).await;
    assert!(!online.is_empty());
    assert_eq!(online, cells(offline.as_ref()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_aligned_vehicles_share_a_map_refusals_are_named_and_watchers_keep_a_replica() {
    let messages = demo_pass(4.0);
    let registry = SessionRegistry::new(settings());
    let session = registry.create(None, SessionSpec::default()).unwrap();
    // rov2 navigates in its own odometry frame, 1 m behind and turned 90° from the map's.
    let t_map_odom2 = transform_from_xyz_rpy([1.0, 0.0, 0.0], [0.0, 0.0, std::f64::consts::FRAC_PI_2]);
    session
        .register_vehicle("rov1", &shipped_rig_toml("tank"), Transform::identity(), "")
        .await
        .unwrap();
    session
        .register_vehicle("rov2", &shipped_rig_toml("tank"), t_map_odom2, "")
        .await
        .unwrap();
    let dup = session
        .register_vehicle("rov2", &shipped_rig_toml("tank"), Transform::identity(), "")
        .await;
    assert!(dup.unwrap_err().to_string().contains("exists already"));

    let mut watch = session.watch(0).await;
    let replica = tokio::spawn(async move {
        let mut replica: BTreeMap<[i64; 3], (f64, VoxelState)> = BTreeMap::new();
        let mut versions = Vec::new();
        while let Some(delta) = watch.next().await {
            if delta.reset {
                replica.clear();
            }
            for (p, e) in &delta.voxels {
                let key = [p.x, p.y, p.z].map(|v| (v / delta.resolution).floor() as i64);
                replica.insert(key, (e.probability, e.state));
            }
            versions.push(delta.version);
        }
        (replica, versions)
    });

    let (reply, mut outcomes) = mpsc::unbounded_channel::<ItemOutcome>();
    let mut sequence = 0;
    let mut ticket = || {
        sequence += 1;
        Some(ItemTicket::new(sequence, "rov", reply.clone()))
    };
    let mut first_ping = None;
    for message in &messages {
        let data: SensorData = message.clone();
        let data2 = match &data {
            SensorData::Pose { stamp, pose } => SensorData::Pose {
                stamp: *stamp,
                pose: t_map_odom2.inverse() * pose,
            },
            other => other.clone(),
        };
        if first_ping.is_none()
            && matches!(
                message,
                SensorData::Ping {
                    role: SonarRole::Horizontal,
                    ..
                }
            )
        {
            first_ping = Some(data.clone());
        }
        session
            .submit("rov1", data, ItemOrigin::default(), ticket())
            .await
            .unwrap();
        session
            .submit("rov2", data2, ItemOrigin::default(), ticket())
            .await
            .unwrap();
    }
    // Refused at the edge: an unknown vehicle, and a mask of the wrong size.
    let unknown = session
        .submit(
            "rov9",
            first_ping.clone().unwrap(),
            ItemOrigin::default(),
            ticket(),
        )
        .await;
    assert_eq!(unknown.unwrap_err().reason, RefusalReason::UnknownVehicle);
    let bad_mask = SensorData::Camera {
        stamp: 100.0,
        mask: Some(LabelImage::empty(64, 48).unwrap()),
        image: None,
    };
    let refusal = session
        .submit("rov1", bad_mask, ItemOrigin::default(), ticket())
        .await
        .unwrap_err();
    assert_eq!(refusal.reason, RefusalReason::Malformed);
    assert!(refusal.message.contains("64 × 48"), "{refusal}");
    // Refused in the pipeline, reported to the ticket: a ping older than the stream.
    let late = ticket().unwrap();
    let late_sequence = late.sequence();
    session
        .submit("rov1", first_ping.unwrap(), ItemOrigin::default(), Some(late))
        .await
        .unwrap();
    session.close().await.unwrap();
    drop(reply);

    let mut refused = Vec::new();
    let mut taken = 0;
    while let Some(outcome) = outcomes.recv().await {
        match outcome.result {
            Ok(()) => taken += 1,
            Err(refusal) => refused.push((outcome.sequence, refusal)),
        }
    }
    assert_eq!(taken, 2 * messages.len());
    assert_eq!(refused.len(), 1, "{refused:?}");
    assert_eq!(refused[0].0, late_sequence);
    assert_eq!(refused[0].1.reason, RefusalReason::OutOfOrder);
    assert!(refused[0].1.message.contains("not after"), "{}", refused[0].1);

    let summary = session.summary().await;
    let [rov1, rov2] = [&summary.vehicles[0], &summary.vehicles[1]];
    assert!(
        rov1.keyframes >= 5 && rov1.keyframes == rov2.keyframes,
        "{rov1:?} {rov2:?}"
    );
    assert_eq!((rov1.rejected, rov2.rejected), (2, 0));
    assert_eq!(summary.map.version, rov1.keyframes + rov2.keyframes);

    // Both vehicles saw the same targets through their alignments: the map has one set of
    // them, not two ghosts a metre apart.
    let occupied = session
        .voxels_in_box(
            seamap_core::geometry::Point::new(-10.0, -10.0, -10.0),
            seamap_core::geometry::Point::new(10.0, 10.0, 10.0),
            StateFilter::OCCUPIED,
        )
        .await
        .unwrap();
    assert!(!occupied.value.is_empty());
    let scene = Scene::demo();
    let far = occupied
        .value
        .iter()
        .filter(|v| scene.distance_to_surface(&v.centre) > 0.1)
        .count();
    assert!(
        far * 10 < occupied.value.len(),
        "{far} of {} occupied voxels are off the targets",
        occupied.value.len()
    );

    // Deleting the session ends the watch; its replica is the map at the last version.
    let map_cells = session.read(cells).await;
    registry.delete(session.id()).unwrap();
    let (replica, versions) = replica.await.unwrap();
    assert_eq!(versions.last(), Some(&summary.map.version));
    assert!(versions.windows(2).all(|w| w[0] < w[1]));
    let map_cells: BTreeMap<[i64; 3], (f64, VoxelState)> = map_cells
        .into_iter()
        .map(|(k, v)| ([k.x, k.y, k.z].map(i64::from), v))
        .collect();
    assert_eq!(replica, map_cells);
    assert!(registry.get(session.id()).is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_ids_skip_what_is_held_and_are_bounded_in_length_and_number() {
    use seamap_proto::convert::sensor_message;
    use seamap_proto::v1;
    use seamap_server::api::IngestStream;
    use std::sync::Arc;

    let registry = Arc::new(SessionRegistry::new(settings()));
    let session = registry.create(Some("ids"), SessionSpec::default()).unwrap();
    session
        .register_vehicle("rov1", &shipped_rig_toml("tank"), Transform::identity(), "")
        .await
        .unwrap();
    let poses: Vec<v1::SensorMessage> = (0..10)
        .map(|k| {
            let pose = SensorData::Pose {
                stamp: f64::from(k) * 0.1,
                pose: Transform::identity(),
            };
            sensor_message("rov1", &pose)
        })
        .collect();
    let request = |stream_id: &str, sequence: u64, message: &v1::SensorMessage| v1::IngestRequest {
        session_id: "ids".into(),
        sequence,
        message: Some(message.clone()),
        stream_id: stream_id.into(),
    };
    // Five items, then the stream again from the start: the five are skipped, not refused.
    let mut first = IngestStream::new(Arc::clone(&registry), 1 << 20, Caller::anyone());
    for (k, m) in poses[..5].iter().enumerate() {
        first.offer(request("survey", k as u64 + 1, m)).await;
    }
    let done = first.finish().await;
    assert_eq!((done.accepted, done.rejected, done.duplicates), (5, 0, 0));
    let mut again = IngestStream::new(Arc::clone(&registry), 1 << 20, Caller::anyone());
    for (k, m) in poses.iter().enumerate() {
        again.offer(request("survey", k as u64 + 1, m)).await;
    }
    let done = again.finish().await;
    assert_eq!(
        (done.accepted, done.rejected, done.duplicates),
        (5, 0, 5),
        "{done:?}"
    );
    assert_eq!(done.acked_through, 10);
    let info = session.vehicle("rov1").unwrap();
    assert_eq!(info.streams, vec![("survey".to_owned(), 10)]);

    // An id longer than the bound, or with a control character, is refused naming the field.
    let mut bad = IngestStream::new(Arc::clone(&registry), 1 << 20, Caller::anyone());
    bad.offer(request(&"x".repeat(129), 1, &poses[0])).await;
    bad.offer(request("a\nb", 2, &poses[0])).await;
    let done = bad.finish().await;
    assert_eq!(done.rejected, 2);
    assert!(
        done.rejections.iter().all(
            |r| r.refusal.reason == RefusalReason::Malformed && r.refusal.message.contains("`stream_id`")
        )
    );

    // A vehicle keeps at most MAX_STREAMS_PER_VEHICLE ids: one more is refused.
    let max = seamap_server::session::MAX_STREAMS_PER_VEHICLE;
    let late = sensor_message(
        "rov1",
        &SensorData::Pose {
            stamp: 100.0,
            pose: Transform::identity(),
        },
    );
    for k in 1..max {
        let mut s = IngestStream::new(Arc::clone(&registry), 1 << 20, Caller::anyone());
        // Old stamps: refused by the pipeline, but held (logged) all the same.
        s.offer(request(&format!("id{k}"), 1, &poses[0])).await;
        s.finish().await;
    }
    let mut over = IngestStream::new(Arc::clone(&registry), 1 << 20, Caller::anyone());
    over.offer(request("one-too-many", 1, &late)).await;
    let done = over.finish().await;
    assert_eq!(done.rejected, 1, "{done:?}");
    assert!(
        done.rejections[0].refusal.message.contains("stream ids"),
        "{:?}",
        done.rejections
    );
}

/// The in-process harness: a session made over HTTP is the registry's, and gRPC shows it;
/// dropping the harness stops its transports.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_created_over_http_in_process_is_the_registrys_and_served_over_grpc() {
    let service = seamap_tests::InProcessService::start(ServiceSettings::default()).await;
    let http = service.http;
    let (status, body) = tokio::task::spawn_blocking(move || {
        seamap_client::http::request(
            http,
            "POST",
            "/v1/sessions",
            r#"{"session_id":"harbour","method":"octo-ss-rgb"}"#,
        )
        .unwrap()
    })
    .await
    .unwrap();
    assert_eq!(status, 201, "{}", String::from_utf8_lossy(&body));
    let session = service.registry.get("harbour").unwrap();
    assert_eq!(
        session.summary().await.spec.method,
        seamap_core::Method::OctoSsRgb
    );
    let mut client = seamap_client::SeamapClient::connect(&service.grpc_url())
        .await
        .unwrap();
    let info = client.get_session("harbour").await.unwrap();
    assert_eq!(info.session_id, "harbour");
    let grpc = service.grpc;
    drop(service);
    seamap_tests::wait_until(
        "the in-process gRPC transport stopped",
        std::time::Duration::from_secs(10),
        || async move { tokio::net::TcpStream::connect(grpc).await.is_err() },
    )
    .await;
}
