//! A session configured with `onnx:<model>` segments the camera frames server-side,
//! through the real ONNX Runtime the server loads at run time; without the runtime the
//! server still starts, serves other sessions, and says what to install.

use seamap_client::SeamapClient;
use seamap_client::ingest::Pace;
use seamap_core::sensors::SensorData;
use seamap_proto::convert::sensor_message;
use seamap_proto::v1;
use seamap_sim::{SensorOptions, render_scene_pass, scene_by_name_or_path};
use seamap_tests::{ServerProcess, test_models};

/// The middle 12 s of the single-disk tank pass (the disk in view), twice: as a vehicle
/// with its own masks sends it, and with colour images instead of masks.
fn streams() -> (Vec<v1::SensorMessage>, Vec<v1::SensorMessage>, String) {
    let mut file = scene_by_name_or_path("tank_single_disk").unwrap();
    file.vehicle.span = (24.0, 36.0);
    let sensing = SensorOptions {
        images: true,
        ..SensorOptions::default()
    };
    let pass = render_scene_pass(&file, &sensing, &mut |_, _| {}).unwrap();
    let (mut with_masks, mut with_images) = (Vec::new(), Vec::new());
    for item in pass {
        let mut imaged = item.clone();
        let mut masked = item;
        if let SensorData::Camera { mask, .. } = &mut imaged {
            *mask = None;
        }
        if let SensorData::Camera { image, .. } = &mut masked {
            *image = None;
        }
        with_masks.push(sensor_message("rov1", &masked));
        with_images.push(sensor_message("rov1", &imaged));
    }
    (with_masks, with_images, file.vehicle.rig_toml)
}

fn onnx_spec(model: &str) -> v1::SessionSpec {
    v1::SessionSpec {
        segmentation: format!("onnx:{model}"),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_onnx_session_segments_plain_images_on_the_server() {
    let runtime = std::env::var("ORT_DYLIB_PATH").expect("tests/run-all.sh sets ORT_DYLIB_PATH");
    let server = ServerProcess::start(&["--no-zenoh", "--log", "warn", "--onnx-runtime", &runtime]);
    let model = test_models().join("yolo-seg-fixed.onnx");
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    let created = client
        .create_session("seg", onnx_spec(model.to_str().unwrap()))
        .await
        .unwrap();
    assert_eq!(
        created.spec.unwrap().segmentation,
        format!("onnx:{}", model.display())
    );
    let (with_masks, with_images, rig) = streams();
    let frames = with_images
        .iter()
        .filter(|m| matches!(m.payload, Some(v1::sensor_message::Payload::CameraFrame(_))))
        .count();
    // The same pass with the vehicle's own masks, for comparison.
    client
        .create_session("masks", v1::SessionSpec::default())
        .await
        .unwrap();
    let mut counters = Vec::new();
    for (session, messages) in [("masks", with_masks), ("seg", with_images)] {
        client
            .register_vehicle(session, "rov1", &rig, None)
            .await
            .unwrap();
        // Real time ×2: the 5 Hz frames reach the one model instance no faster than it works.
        let report = client
            .stream(session, messages, Pace::RealTime(2.0), |_| {})
            .await
            .unwrap();
        assert_eq!(report.last.rejected, 0, "{:?}", report.rejections);
        let closed = client.close_session(session).await.unwrap();
        counters.push(closed.vehicles[0].counters.unwrap());
    }
    let [vehicle_masks, counters] = counters.try_into().unwrap();
    let (status, body) = seamap_client::http::request(server.http, "GET", "/metrics", "").unwrap();
    assert_eq!(status, 200);
    let metrics = String::from_utf8_lossy(&body).into_owned();
    let value = |name: &str| -> u64 {
        metrics
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{name} ")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{name} missing from /metrics"))
    };
    let segmented = value("seamap_frames_segmented_total");
    println!(
        "{frames} frames, {segmented} segmented; server masks {counters:?}; vehicle masks {vehicle_masks:?}"
    );
    assert!(
        segmented as f64 >= 0.9 * frames as f64,
        "{segmented} of {frames} frames segmented"
    );
    // The server's regions reached fusion as often as the vehicle's own did.
    assert_eq!(counters.keyframes, vehicle_masks.keyframes);
    assert!(counters.keyframes > 5, "{counters:?}");
    assert!(
        counters.sonar_only_keyframes <= vehicle_masks.sonar_only_keyframes + 1,
        "server masks {counters:?}, vehicle masks {vehicle_masks:?}"
    );
    let stats = client.statistics("seg").await.unwrap();
    assert!(stats.occupied > 0, "{stats:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_the_runtime_the_server_serves_other_sessions_and_says_what_to_install() {
    let server = ServerProcess::start_with(
        &[
            "--no-zenoh",
            "--log",
            "warn",
            "--onnx-runtime",
            "/nonexistent/libonnxruntime.so",
        ],
        |command| {
            command.env_remove("ORT_DYLIB_PATH");
        },
    );
    let model = test_models().join("yolo-seg-fixed.onnx");
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    let refused = client
        .create_session("seg", onnx_spec(model.to_str().unwrap()))
        .await
        .unwrap_err();
    let status = refused.downcast_ref::<tonic::Status>().expect("a gRPC status");
    assert_eq!(status.code(), tonic::Code::FailedPrecondition);
    for words in [
        "/nonexistent/libonnxruntime.so",
        "pip install onnxruntime==1.32.0",
        "ORT_DYLIB_PATH",
    ] {
        assert!(
            status.message().contains(words),
            "{words:?} not in: {}",
            status.message()
        );
    }
    // Everything else works.
    client
        .create_session("masks", v1::SessionSpec::default())
        .await
        .unwrap();
    assert_eq!(client.list_sessions().await.unwrap().len(), 1);
}
