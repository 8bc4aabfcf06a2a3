//! The Foxglove WebSocket server against the real binary, read by a Python client written
//! from Foxglove's published protocol (`tests/python/foxglove_client.py`, the `websockets`
//! package): while a session is fed, the client sees the scene grow, and what it decodes
//! last equals the map (cubes and points against a box query), the vehicle's newest pose
//! and its newest pings; mistakes get status messages; tokens limit what is advertised;
//! with `[tls]` it serves `wss://`.

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

use seamap_client::SeamapClient;
use seamap_proto::v1;
use seamap_tests::certificates::{certificates, write_certificates};
use seamap_tests::{
    ServerProcess, create_token, demo_messages, http_json, python, stream_and_settle, tank_session,
};
use serde_json::{Value, json};

fn client_script() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("python/foxglove_client.py")
}

/// Rounded to 10 µm: a voxel centre as f32 or f64.
fn key(values: &[Value]) -> Vec<i64> {
    values
        .iter()
        .map(|v| (v.as_f64().unwrap() * 1e5).round() as i64)
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn foxglove_shows_the_live_map_poses_and_pings() {
    let server = ServerProcess::start(&["--foxglove", "127.0.0.1:0", "--no-zenoh", "--log", "warn"]);
    let listen = server.listening("foxglove");
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    tank_session(&mut client, "fox", "rov1").await;

    let observer = |options: &[&str]| {
        let mut child = Command::new(python())
            .arg(client_script())
            .args([
                "observe",
                &format!("ws://{listen}"),
                "fox",
                "--idle",
                "3",
                "--until-eof",
            ])
            .args(options)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        assert_eq!(line.trim(), "ready");
        (child, stdout)
    };
    // Told the pass is over (its standard input closed), an observer reads on until the
    // server has been quiet for its idle time.
    let finish = |(mut child, mut stdout): (std::process::Child, BufReader<std::process::ChildStdout>)| {
        drop(child.stdin.take());
        let mut out = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut out).unwrap();
        assert!(child.wait().unwrap().success());
        serde_json::from_str::<Value>(&out).unwrap()
    };
    let prompt = observer(&[]);
    // One that reads nothing for 4 s while the map is made.
    let stalled = observer(&["--stall", "4"]);

    let seconds = 8.0;
    stream_and_settle(&client, &server, "fox", "rov1", seconds).await;
    let seen = finish(prompt);
    let behind = finish(stalled);
    let topics = &seen["topics"];
    for (topic, entry) in topics.as_object().unwrap() {
        println!(
            "{topic}: {} {} messages over {:.2} s",
            entry["count"], entry["schema"], entry["receive_span_s"]
        );
    }
    assert_eq!(seen["server_info"]["capabilities"], json!([]));

    // The scene grew while the session was fed, and ends equal to the map.
    let occupied = json!({ "min": [-1e6, -1e6, -1e6], "max": [1e6, 1e6, 1e6], "states": ["occupied"] });
    let map = http_json(&server, "POST", "/v1/sessions/fox/box", &occupied.to_string());
    let voxels = map["voxels"].as_array().unwrap();
    assert!(voxels.len() > 500, "the pass maps part of the tank");
    let scene = &topics["/fox/voxels"];
    let counts: BTreeSet<u64> = scene["cube_counts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap())
        .collect();
    println!("scene cube counts: {counts:?}");
    assert!(counts.len() >= 2, "the scene was sent once only");
    let centres: BTreeSet<Vec<i64>> = voxels
        .iter()
        .map(|v| key(v["centre"].as_array().unwrap()))
        .collect();
    let cubes: BTreeSet<Vec<i64>> = scene["last"]["cubes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| key(c.as_array().unwrap()))
        .collect();
    assert_eq!(scene["last"]["cubes"].as_array().unwrap().len(), voxels.len());
    assert!(
        cubes == centres,
        "the last scene's cubes are not the map's occupied voxels"
    );
    let behind_scene = &behind["topics"]["/fox/voxels"];
    println!(
        "the stalled client's cube counts: {}",
        behind_scene["cube_counts"]
    );
    let behind_cubes: BTreeSet<Vec<i64>> = behind_scene["last"]["cubes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| key(c.as_array().unwrap()))
        .collect();
    assert!(
        behind_cubes == centres,
        "the stalled client's last scene is not the map"
    );
    assert_eq!(scene["last"]["frame_id"], "fox/map");
    assert_eq!(scene["last"]["size"], 0.025);

    let cloud = &topics["/fox/occupied"]["last"];
    let mut points: Vec<(Vec<i64>, f64)> = cloud["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let p = p.as_array().unwrap();
            (key(&p[..3]), p[3].as_f64().unwrap())
        })
        .collect();
    let mut expected: Vec<(Vec<i64>, f64)> = voxels
        .iter()
        .map(|v| {
            (
                key(v["centre"].as_array().unwrap()),
                v["probability"].as_f64().unwrap(),
            )
        })
        .collect();
    points.sort_by(|a, b| a.0.cmp(&b.0));
    expected.sort_by(|a, b| a.0.cmp(&b.0));
    assert_eq!(points.len(), expected.len());
    for ((got, p), (want, q)) in points.iter().zip(&expected) {
        assert_eq!(got, want);
        assert!((p - q).abs() < 1e-6, "probability {p} for {q}");
    }

    // The newest pose, as the path endpoint has it.
    let path = http_json(&server, "GET", "/v1/sessions/fox/vehicles/rov1/path", "");
    let tf = &topics["/fox/tf"]["by_child"]["fox/rov1"];
    assert_eq!(tf["parent"], "fox/map");
    let latest = &path["pose"];
    assert!((tf["stamp"].as_f64().unwrap() - latest["stamp_s"].as_f64().unwrap()).abs() < 1e-9);
    for (got, want) in tf["translation"]
        .as_array()
        .unwrap()
        .iter()
        .zip(latest["xyz"].as_array().unwrap())
    {
        assert!(
            (got.as_f64().unwrap() - want.as_f64().unwrap()).abs() < 1e-9,
            "{tf} vs {latest}"
        );
    }

    // The newest ping of each sonar, laid out as it came.
    for (role, name) in [
        (v1::SonarRole::Horizontal, "horizontal"),
        (v1::SonarRole::Vertical, "vertical"),
    ] {
        let last = demo_messages("rov1", seconds)
            .into_iter()
            .rev()
            .find_map(|m| match m.payload {
                Some(v1::sensor_message::Payload::SonarPing(p)) if p.role == role as i32 => Some(p),
                _ => None,
            })
            .unwrap();
        let image = &topics[format!("/fox/rov1/sonar/{name}").as_str()]["last"];
        assert!(
            (image["stamp"].as_f64().unwrap() - last.stamp_s).abs() < 1e-9,
            "{name}: {image}"
        );
        assert_eq!(image["width"], last.beam_count);
        assert_eq!(image["height"], last.range_count);
        assert_eq!(image["encoding"], "mono8");
        assert_eq!(image["bytes"], last.beam_count * last.range_count);
        assert_eq!(image["frame_id"], "fox/rov1");
    }

    // Each mistake named.
    let statuses: Vec<&str> = seen["statuses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["message"].as_str().unwrap())
        .collect();
    for expected in [
        "subscribe: no channel 4000000 is advertised",
        "subscribe: subscription id 0 is in use",
        "op \"getParameters\" needs a capability this server does not offer",
        "this server takes no binary messages",
    ] {
        assert!(
            statuses.iter().any(|s| s.starts_with(expected)),
            "{expected:?} not in {statuses:?}"
        );
    }
}

fn channels(url: &str, options: &[&str]) -> Value {
    let out = Command::new(python())
        .arg(client_script())
        .args(["channels", url])
        .args(options)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn foxglove_advertises_only_what_a_token_may_read() {
    let (admin, admin_entry) = create_token("ops", &["admin"]);
    let (reader, reader_entry) = create_token("planner", &["read:a"]);
    let dir = std::env::temp_dir().join(format!("seamap-foxglove-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tokens = dir.join("tokens.toml");
    std::fs::write(&tokens, [admin_entry, reader_entry].join("\n")).unwrap();
    let server = ServerProcess::start(&[
        "--auth-tokens-file",
        tokens.to_str().unwrap(),
        "--foxglove",
        "127.0.0.1:0",
        "--no-zenoh",
    ]);
    let listen = server.listening("foxglove");
    let mut client = SeamapClient::connect(&server.grpc_url())
        .await
        .unwrap()
        .with_token(&admin)
        .unwrap();
    for session in ["a", "b"] {
        tank_session(&mut client, session, "rov1").await;
    }
    let url = format!("ws://{listen}");

    let refused = channels(&url, &[]);
    assert_eq!(refused["refused"], 401, "{refused}");
    let forged = format!("smk_{}", "0".repeat(64));
    assert_eq!(channels(&url, &["--token", &forged])["refused"], 401);
    let without = channels(&url, &["--token", &admin, "--no-subprotocol"]);
    assert_eq!(without["refused"], 400, "{without}");
    assert!(
        without["body"]
            .as_str()
            .unwrap()
            .contains("foxglove.websocket.v1")
    );

    let topics = |token: &str| -> Vec<String> {
        channels(&url, &["--token", token])["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_str().unwrap().to_owned())
            .collect()
    };
    let per_session = |s: &str| {
        [
            "occupied",
            "rov1/sonar/horizontal",
            "rov1/sonar/vertical",
            "tf",
            "voxels",
        ]
        .map(|t| format!("/{s}/{t}"))
        .to_vec()
    };
    assert_eq!(topics(&reader), per_session("a"));
    assert_eq!(topics(&admin), [per_session("a"), per_session("b")].concat());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn foxglove_serves_wss_with_the_servers_certificate() {
    let dir = std::env::temp_dir().join(format!("seamap-foxglove-tls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pems = certificates("seamap foxglove");
    let (ca, cert, key) = write_certificates(&dir, &pems);
    let server = ServerProcess::start(&[
        "--no-zenoh",
        "--tls-cert",
        cert.to_str().unwrap(),
        "--tls-key",
        key.to_str().unwrap(),
        "--foxglove",
        "127.0.0.1:0",
    ]);
    let port = server.listening("foxglove").port();
    let url = format!("https://localhost:{}", server.grpc.port());
    let mut client = SeamapClient::connect_tls(&url, pems.0.as_bytes()).await.unwrap();
    tank_session(&mut client, "secure", "rov1").await;
    let got = channels(
        &format!("wss://localhost:{port}"),
        &["--ca", ca.to_str().unwrap()],
    );
    assert!(
        got["topics"]
            .as_array()
            .unwrap()
            .contains(&json!("/secure/voxels")),
        "{got}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
