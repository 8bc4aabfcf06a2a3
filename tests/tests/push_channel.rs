//! The HTTP push channel (`GET /v1/sessions/{id}/watch`, Server-Sent Events) against the
//! real server: Python clients keep a replica from the deltas, and it equals a box query
//! of the whole map; one that stalls behind a 4 KB receive buffer is sent a reset in place
//! of what it left unread (not a backlog the server holds for it) and ends equal too.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use seamap_client::SeamapClient;
use seamap_client::http::request;
use seamap_tests::{ServerProcess, http_json, python, stream_and_settle, tank_session};
use serde_json::{Value, json};

/// `watch_map.py` started with `options`, once it says its stream is open.
fn watcher(server: &ServerProcess, options: &[&str]) -> Child {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/watch_map.py");
    let mut child = Command::new(python())
        .arg(script)
        .arg(server.http.to_string())
        .arg("push")
        .args(options)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready");
    child
}

fn replica(child: Child) -> Value {
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    serde_json::from_slice(&out.stdout).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_from_the_push_channel_equals_the_map_and_a_stalled_one_gets_a_reset() {
    let dir = std::env::temp_dir().join(format!("seamap-push-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("seamap.toml");
    std::fs::write(&config, "[limits]\nwatch_backlog_bytes = 524288\n").unwrap();
    let server = ServerProcess::start(&[
        "--config",
        config.to_str().unwrap(),
        "--no-zenoh",
        "--log",
        "warn",
    ]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    tank_session(&mut client, "push", "rov1").await;

    let prompt = watcher(&server, &["--idle", "4"]);
    let stalled = watcher(&server, &["--stall", "5", "--idle", "4"]);
    stream_and_settle(&client, &server, "push", "rov1", 8.0).await;
    let whole = json!({ "min": [-1e6, -1e6, -1e6], "max": [1e6, 1e6, 1e6], "states": ["occupied", "free", "unknown"] });
    let map = http_json(&server, "POST", "/v1/sessions/push/box", &whole.to_string());
    let mut expected: Vec<Value> = map["voxels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            let c = &v["centre"];
            json!([c[0], c[1], c[2], v["probability"], v["state"]])
        })
        .collect();
    expected.sort_by_key(Value::to_string);
    assert!(expected.len() > 1000, "the pass maps part of the tank");

    for (name, child) in [("prompt", prompt), ("stalled", stalled)] {
        let got = replica(child);
        println!(
            "{name}: {} events, the first a reset: {}, {} resets after it, {} voxels at version {}",
            got["events"],
            got["first_is_reset"],
            got["resets_after_first"],
            got["voxels"].as_array().unwrap().len(),
            got["map_version"]
        );
        assert_eq!(got["map_version"], map["map_version"], "{name}");
        let mut voxels = got["voxels"].as_array().unwrap().clone();
        voxels.sort_by_key(Value::to_string);
        assert!(voxels == expected, "{name}'s replica differs from the map");
        if name == "stalled" {
            assert!(
                got["resets_after_first"].as_u64().unwrap() >= 1,
                "no reset after the first event"
            );
        }
    }
    let (_, metrics) = request(server.http, "GET", "/metrics", "").unwrap();
    let metrics = String::from_utf8(metrics).unwrap();
    assert!(
        metrics.lines().any(
            |l| l.starts_with("seamap_limit_reached_total{limit=\"watch_backlog\"}") && !l.ends_with(" 0")
        ),
        "the reset is counted"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
