//! The viewer page in headless Chromium (Debian's `chromium`, driven by Playwright for
//! Python) against the real server fed the tank pass: the page lists the session, draws as
//! many voxel instances as the session has occupied voxels, follows a second vehicle's
//! deltas to the new count within 2 s of each map version, shows for a clicked voxel the
//! probability the point query returns, fits its session list in its panel at 1280 × 800
//! (a 64-character id listed too), and logs no console error. The screenshot is left
//! in Cargo's test directory (`target/tmp/viewer.png`). The same session exported for
//! Foxglove (`seamap export --format mcap`) reads back with the `mcap` package.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};

use seamap_client::SeamapClient;
use seamap_client::http::request;
use seamap_core::geometry::transform_from_xyz_rpy;
use seamap_proto::convert::transform_to_wire;
use seamap_proto::v1;
use seamap_tests::{ServerProcess, demo_messages, http_json, python, stream_and_settle, tank_session};
use serde_json::{Value, json};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_viewer_draws_the_map_follows_its_deltas_and_answers_a_click() {
    let server = ServerProcess::start(&["--no-zenoh", "--log", "warn"]);
    let client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    let mut admin = client.clone();
    tank_session(&mut admin, "tank", "rov1").await;
    // The longest id a session may have, listed beside the tank's: the list must still fit.
    let long_id = "survey-of-the-north-harbour-wall-by-rov1-and-rov2-second-pass-02";
    let (status, body) = request(
        server.http,
        "POST",
        "/v1/sessions",
        &json!({ "session_id": long_id, "method": "octo-ss-rgb" }).to_string(),
    )
    .unwrap();
    assert_eq!(status, 201, "{}", String::from_utf8_lossy(&body));
    let rig = include_str!("../../deploy/rigs/tank.toml");
    stream_and_settle(&client, &server, "tank", "rov1", 8.0).await;
    let occupied = http_json(&server, "GET", "/v1/sessions/tank/statistics", "")["occupied"]
        .as_u64()
        .unwrap();
    assert!(occupied > 100, "the pass maps part of the tank: {occupied}");

    let screenshot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("viewer.png");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/viewer_check.py");
    let mut page = Command::new(python())
        .arg(script)
        .arg(format!("http://{}", server.http))
        .arg("tank")
        .arg(&screenshot)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut said = BufReader::new(page.stdout.take().unwrap());
    let mut line = String::new();
    said.read_line(&mut line).unwrap();
    let loaded: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(loaded.first(), Some(&"loaded"), "{line}");
    assert_eq!(
        loaded[1].parse::<u64>().unwrap(),
        occupied,
        "instances drawn on load"
    );
    println!("page loaded the {occupied}-voxel map in {} ms", loaded[2]);

    // A second vehicle, a metre and a half along x, adds voxels the page must follow.
    let beside = transform_to_wire(&transform_from_xyz_rpy([1.5, 0.0, 0.0], [0.0; 3]));
    admin
        .register_vehicle("tank", "rov2", rig, Some(beside))
        .await
        .unwrap();
    let seen = stream_and_settle(&client, &server, "tank", "rov2", 6.0).await;
    let statistics = http_json(&server, "GET", "/v1/sessions/tank/statistics", "");
    let (version, now_occupied) = (
        statistics["map_version"].as_u64().unwrap(),
        statistics["occupied"].as_u64().unwrap(),
    );
    assert_ne!(now_occupied, occupied);
    let mut stdin = page.stdin.take().unwrap();
    writeln!(stdin, "done {version}").unwrap();
    line.clear();
    said.read_line(&mut line).unwrap();
    assert!(page.wait().unwrap().success(), "{line}");
    let result: Value = serde_json::from_str(&line).unwrap();
    assert_eq!(result["listed"], json!(1), "the session list shows the session");
    // The session list fits its panel at 1280 × 800: no horizontal scrollbar, every
    // column, the state whole, inside the panel.
    let table = &result["session_table"];
    let px = |key: &str| table[key].as_f64().unwrap_or_else(|| panic!("{key}: {table}"));
    assert_eq!(table["rows"], json!(2), "{table}");
    assert!(
        px("table_scroll_width") <= px("table_client_width"),
        "the session table overflows: {table}"
    );
    assert!(
        px("panel_scroll_width") <= px("panel_client_width"),
        "the panel scrolls sideways: {table}"
    );
    assert!(
        px("table_past_panel") <= 0.5 && px("state_past_panel") <= 0.5,
        "{table}"
    );
    assert!(
        px("state_scroll_width") <= px("state_client_width"),
        "the state is cut: {table}"
    );
    assert_eq!(
        result["voxels"],
        json!(now_occupied),
        "instances drawn after the deltas"
    );
    assert_eq!(result["map_version"], json!(version));

    // Each version the server reached was drawn within 2 s.
    let mut drawn: Vec<(u64, f64)> = result["drawn_at"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(v, t)| (v.parse().unwrap(), t.as_f64().unwrap()))
        .collect();
    drawn.sort_by_key(|d| d.0);
    let mut latencies: Vec<f64> = seen
        .iter()
        .skip(1) // the version before rov2's first delta
        .map(|(v, at)| {
            let shown = drawn
                .iter()
                .find(|(d, _)| d >= v)
                .unwrap_or_else(|| panic!("version {v} never drawn"));
            shown.1 - at
        })
        .collect();
    latencies.sort_by(f64::total_cmp);
    let worst = *latencies.last().unwrap();
    println!(
        "delta to screen over {} versions: median {:.3} s, worst {worst:.3} s",
        latencies.len(),
        latencies[latencies.len() / 2]
    );
    assert!(worst < 2.0, "a version took {worst:.2} s to be drawn");

    // The clicked voxel shows what the point query says of it.
    let centre = &result["click"]["centre"];
    let answer = http_json(
        &server,
        "POST",
        "/v1/sessions/tank/occupancy",
        &json!({ "points": [centre] }).to_string(),
    );
    assert_eq!(
        result["click"]["probability"].as_f64(),
        answer["estimates"][0]["probability"].as_f64()
    );
    assert_eq!(answer["estimates"][0]["state"], "occupied");
    assert_eq!(result["console_errors"], json!([]), "the page logged errors");

    // Each vehicle's path: one point per keyframe, its newest pose in the map frame (rov2's
    // odometry moved by its alignment), its rig's fans and frustum; the page drew both.
    let session = http_json(&server, "GET", "/v1/sessions/tank", "");
    let mut points = 0;
    for vehicle in session["vehicles"].as_array().unwrap() {
        let id = vehicle["vehicle_id"].as_str().unwrap();
        let path = http_json(
            &server,
            "GET",
            &format!("/v1/sessions/tank/vehicles/{id}/path"),
            "",
        );
        let kept = path["keyframes"]["stamp_s"].as_array().unwrap().len();
        assert_eq!(kept as u64, vehicle["keyframes"].as_u64().unwrap(), "{id}");
        assert_eq!(path["keyframes"]["xyz_m"].as_array().unwrap().len(), 3 * kept);
        assert_eq!(path["rig"]["camera"]["corner_rays"].as_array().unwrap().len(), 4);
        assert!(path["rig"]["vertical"]["max_range_m"].as_f64().unwrap() > 0.0);
        points += kept;
    }
    let rov2 = http_json(&server, "GET", "/v1/sessions/tank/vehicles/rov2/path", "");
    let last_pose = demo_messages("rov2", 6.0)
        .into_iter()
        .rev()
        .find_map(|m| match m.payload {
            Some(v1::sensor_message::Payload::Pose(p)) => Some(p),
            _ => None,
        })
        .unwrap();
    let xyz = &rov2["pose"]["xyz"];
    assert!(
        (xyz[0].as_f64().unwrap() - (last_pose.x + 1.5)).abs() < 1e-9,
        "{xyz}"
    );
    assert!((xyz[1].as_f64().unwrap() - last_pose.y).abs() < 1e-9, "{xyz}");
    assert_eq!(rov2["pose"]["stamp_s"].as_f64(), Some(last_pose.stamp_s));
    let (status, _) = request(server.http, "GET", "/v1/sessions/tank/vehicles/rov9/path", "").unwrap();
    assert_eq!(status, 404);
    assert_eq!(result["vehicles"], json!(2), "the page draws both vehicles");
    // With free voxels shown there are more than the page draws as cubes: points, as many.
    let free = statistics["free"].as_u64().unwrap();
    assert_eq!(result["with_free"]["voxels"], json!(now_occupied + free));
    assert_eq!(result["with_free"]["drawn_as"], "points");
    println!(
        "{} frames/s drawing {} voxels as points",
        result["with_free"]["fps"],
        now_occupied + free
    );
    assert_eq!(
        result["path_points"],
        json!(points),
        "the page draws every path point"
    );
    // The same map and paths for Foxglove: `seamap export --format mcap`, read back with
    // the `mcap` package.
    let mcap = Path::new(env!("CARGO_TARGET_TMPDIR")).join("tank.mcap");
    let out = Command::new(seamap_tests::workspace_binary("seamap"))
        .args([
            "--server",
            &server.grpc_url(),
            "export",
            "--session",
            "tank",
            "--format",
            "mcap",
            "--out",
        ])
        .arg(&mcap)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/read_foxglove_mcap.py");
    let out = Command::new(python()).arg(script).arg(&mcap).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let read: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        read["channels"],
        json!({
            "/seamap/voxels": ["foxglove.SceneUpdate", "jsonschema", "json"],
            "/seamap/occupied": ["foxglove.PointCloud", "jsonschema", "json"],
            "/tf": ["foxglove.FrameTransform", "jsonschema", "json"],
        })
    );
    assert_eq!(read["cubes"], json!(now_occupied));
    assert_eq!(read["cube_edge"], statistics["resolution_m"]);
    assert_eq!(read["cloud_points"], json!(now_occupied));
    assert_eq!(read["cloud_fields"], json!(["x", "y", "z", "probability"]));
    let keyframes = |id: &str| {
        session["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .find(|v| v["vehicle_id"] == id)
            .unwrap()["keyframes"]
            .clone()
    };
    assert_eq!(
        read["tf_children"],
        json!({ "rov1": keyframes("rov1"), "rov2": keyframes("rov2") })
    );
    assert_eq!(read["messages"]["/seamap/voxels"], json!(1));

    println!(
        "{} frames/s drawing {now_occupied} voxels; screenshot {}",
        result["fps"],
        screenshot.display()
    );
}
