//! What planners ask, against the real server: over HTTP each point's clearance equals a
//! brute-force search of the occupied voxels (a box query of the whole map), and a path
//! check's first contact, tube, unknown fraction and least clearance equal the same
//! computed by brute force from the map's voxels; gRPC and Zenoh answer the same, and
//! the occupancy grid too.

use std::collections::HashMap;

use prost::Message;
use seamap_client::SeamapClient;
use seamap_client::http::request;
use seamap_core::rng::SeededRng;
use seamap_proto::v1;
use seamap_tests::{
    ServerProcess, free_port, http_json, stream_and_settle, tank_session, wait_until, zenoh_query,
};
use serde_json::{Value, json};

const RES: f64 = 0.025;

fn key(p: [f64; 3]) -> [i64; 3] {
    p.map(|v| (v / RES).floor() as i64)
}

fn centre(k: [i64; 3]) -> [f64; 3] {
    k.map(|i| (i as f64 + 0.5) * RES)
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn xyz(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [
        a[0].as_f64().unwrap(),
        a[1].as_f64().unwrap(),
        a[2].as_f64().unwrap(),
    ]
}

fn ikey(v: &Value) -> [i64; 3] {
    let a = v.as_array().unwrap();
    [
        a[0].as_i64().unwrap(),
        a[1].as_i64().unwrap(),
        a[2].as_i64().unwrap(),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clearance_and_path_checks_equal_brute_force_on_the_map() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let server = ServerProcess::start(&["--zenoh-listen", &endpoint, "--log", "warn"]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    tank_session(&mut client, "plan", "rov1").await;
    stream_and_settle(&client, &server, "plan", "rov1", 6.0).await;

    let whole = json!({ "min": [-1e6, -1e6, -1e6], "max": [1e6, 1e6, 1e6], "states": ["occupied", "free", "unknown"] });
    let map = http_json(&server, "POST", "/v1/sessions/plan/box", &whole.to_string());
    let states: HashMap<[i64; 3], String> = map["voxels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| (key(xyz(&v["centre"])), v["state"].as_str().unwrap().to_owned()))
        .collect();
    let occupied: Vec<[f64; 3]> = states
        .iter()
        .filter(|(_, s)| *s == "occupied")
        .map(|(k, _)| centre(*k))
        .collect();
    assert!(occupied.len() > 300, "the pass maps the balls");
    let nearest = |p: [f64; 3]| {
        occupied
            .iter()
            .map(|o| dist(centre(key(p)), *o))
            .fold(f64::INFINITY, f64::min)
    };

    // Clearance at points around the balls (1.5–2.6 m ahead), a fixed pseudo-random set.
    let mut rng = SeededRng::new(12345);
    let mut uniform = || rng.uniform();
    // And some 5.5 m ahead, beyond the field's 2 m.
    let points: Vec<[f64; 3]> = (0..2200)
        .map(|i| {
            let x = if i < 2000 {
                0.2 + 3.0 * uniform()
            } else {
                5.5 + 0.5 * uniform()
            };
            [x, -1.2 + 2.4 * uniform(), -0.6 + 1.0 * uniform()]
        })
        .collect();
    let answer = http_json(
        &server,
        "POST",
        "/v1/sessions/plan/clearance",
        &json!({ "points": points }).to_string(),
    );
    assert_eq!(answer["map_version"], map["map_version"]);
    let max = answer["max_distance_m"].as_f64().unwrap();
    assert!((max - 2.0).abs() < 1e-9);
    let (mut within, mut beyond) = (0, 0);
    for (p, c) in points.iter().zip(answer["clearances"].as_array().unwrap()) {
        let want = nearest(*p);
        assert_eq!(ikey(&c["key"]), key(*p));
        if want <= max + 1e-9 {
            within += 1;
            let got = c["distance_m"]
                .as_f64()
                .unwrap_or_else(|| panic!("{p:?}: none, want {want}"));
            assert!((got - want).abs() < 1e-9, "{p:?}: {got} vs {want}");
            let o = xyz(&c["obstacle"]["centre"]);
            assert!((dist(centre(key(*p)), o) - want).abs() < 1e-9);
            if want > 0.0 {
                let g = xyz(&c["gradient"]);
                let away = centre(key(*p)).map(|v| v);
                for a in 0..3 {
                    assert!((g[a] - (away[a] - o[a]) / want).abs() < 1e-9, "{c}");
                }
            }
        } else {
            beyond += 1;
            assert!(c["distance_m"].is_null(), "{p:?}: {c} beyond {max} m");
        }
    }
    println!("clearance: {within} points within {max} m of an obstacle, {beyond} beyond");
    assert!(within >= 2000 && beyond >= 200);

    // A path along y = 0.15, z = 0.05 through the nearest ball (r = 0.12 m at x = 1.6).
    let (a, b, radius) = ([0.3, 0.15, 0.05], [2.9, 0.15, 0.05], 0.1);
    let check = http_json(
        &server,
        "POST",
        "/v1/sessions/plan/check_path",
        &json!({ "waypoints": [a, b], "radius_m": radius }).to_string(),
    );
    assert_eq!(check["map_version"], map["map_version"]);
    // By brute force: the tube's voxels, the first contact and the unknown ones.
    let length = dist(a, b);
    let u = [
        (b[0] - a[0]) / length,
        (b[1] - a[1]) / length,
        (b[2] - a[2]) / length,
    ];
    let (lo, hi) = (
        key([a[0] - radius, a[1] - radius, a[2] - radius]),
        key([b[0] + radius, b[1] + radius, b[2] + radius]),
    );
    let (mut tube, mut unknown, mut first): (usize, usize, Option<(f64, [i64; 3])>) = (0, 0, None);
    for x in lo[0]..=hi[0] {
        for y in lo[1]..=hi[1] {
            for z in lo[2]..=hi[2] {
                let c = centre([x, y, z]);
                let ac = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                let s = (ac[0] * u[0] + ac[1] * u[1] + ac[2] * u[2]).clamp(0.0, length);
                let foot = [a[0] + u[0] * s, a[1] + u[1] * s, a[2] + u[2] * s];
                if dist(c, foot) > radius {
                    continue;
                }
                tube += 1;
                match states.get(&[x, y, z]).map(String::as_str) {
                    None | Some("unknown") => unknown += 1,
                    Some("occupied") => {
                        let along = ac[0] * u[0] + ac[1] * u[1] + ac[2] * u[2];
                        let perp2 = ac.iter().map(|v| v * v).sum::<f64>() - along * along;
                        let contact = (along - (radius * radius - perp2).sqrt()).max(0.0);
                        if first.is_none_or(|f| (contact, [x, y, z]) < f) {
                            first = Some((contact, [x, y, z]));
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    println!("check_path: {check}");
    assert_eq!(check["tube_voxels"], tube);
    assert_eq!(check["unknown_voxels"], unknown);
    let (contact, obstacle) = first.expect("the path meets the ball");
    let blocked = &check["blocked"];
    assert_eq!(ikey(&blocked["obstacle"]["key"]), obstacle);
    assert!((blocked["along_m"].as_f64().unwrap() - contact).abs() < 1e-9);
    // The tube's edge meets the ball's face (x = 1.48) a radius before it.
    assert!((1.3..1.45).contains(&(contact + 0.3)), "{contact}");
    // The least clearance: every half voxel along the path.
    let samples = (length / (0.5 * RES)).ceil() as usize;
    let least = (0..=samples)
        .map(|i| {
            let s = length * i as f64 / samples as f64;
            nearest([a[0] + u[0] * s, a[1] + u[1] * s, a[2] + u[2] * s])
        })
        .fold(f64::INFINITY, f64::min);
    assert!((check["least_clearance"]["distance_m"].as_f64().unwrap() - least).abs() < 1e-9);

    // With unknown as an obstacle: 0 in any voxel not known free, else the distance to the
    // nearest such voxel, searched cube by cube (a voxel k cubes out is at least k away).
    let free = |k: [i64; 3]| states.get(&k).is_some_and(|s| s == "free");
    let nearest_not_free = |p: [f64; 3]| -> f64 {
        let c = key(p);
        let mut best = f64::INFINITY;
        for r in 0..=80i64 {
            if best <= r as f64 * RES {
                break;
            }
            for x in -r..=r {
                for y in -r..=r {
                    for z in -r..=r {
                        if x.abs().max(y.abs()).max(z.abs()) != r {
                            continue;
                        }
                        let q = [c[0] + x, c[1] + y, c[2] + z];
                        if !free(q) {
                            best = best.min(dist(centre(c), centre(q)));
                        }
                    }
                }
            }
        }
        best
    };
    // Points in free voxels (every 20th, sorted) and the random ones.
    let mut free_keys: Vec<[i64; 3]> = states
        .iter()
        .filter(|(_, s)| *s == "free")
        .map(|(k, _)| *k)
        .collect();
    free_keys.sort();
    let wary_points: Vec<[f64; 3]> = free_keys
        .iter()
        .step_by(20)
        .map(|k| centre(*k))
        .chain(points[..200].iter().copied())
        .collect();
    let wary_points = &wary_points;
    let wary = http_json(
        &server,
        "POST",
        "/v1/sessions/plan/clearance",
        &json!({ "points": wary_points, "obstacles": "occupied_or_unknown" }).to_string(),
    );
    let mut inside_free = 0;
    for (p, c) in wary_points.iter().zip(wary["clearances"].as_array().unwrap()) {
        let want = nearest_not_free(*p);
        let got = c["distance_m"].as_f64().unwrap();
        assert!((got - want).abs() < 1e-9, "{p:?}: {got} vs {want}");
        inside_free += usize::from(want > 0.0);
    }
    println!(
        "occupied or unknown: {inside_free} of {} points in free voxels",
        wary_points.len()
    );
    assert!(inside_free > 200, "the test must reach into free space");

    // gRPC and Zenoh give the same answers.
    let peer = seamap_client::zenoh_peer(&endpoint, &Default::default())
        .await
        .unwrap();
    let wire_points: Vec<seamap_core::geometry::Point> = points
        .iter()
        .map(|p| seamap_core::geometry::Point::new(p[0], p[1], p[2]))
        .collect();
    let grpc = client
        .clearance("plan", &wire_points, v1::Obstacles::Unspecified)
        .await
        .unwrap();
    let zenoh = v1::ClearanceResponse::decode(
        zenoh_query(
            &peer,
            "seamap/plan/map/clearance",
            v1::ClearanceRequest {
                session_id: "plan".into(),
                xyz_m: points.iter().flatten().copied().collect(),
                obstacles: v1::Obstacles::Occupied as i32,
            }
            .encode_to_vec(),
        )
        .await
        .unwrap()
        .as_slice(),
    )
    .unwrap();
    assert_eq!(grpc.map_version, zenoh.map_version);
    for (i, c) in answer["clearances"].as_array().unwrap().iter().enumerate() {
        let http = c["distance_m"].as_f64().unwrap_or(f64::NAN);
        for wire in [&grpc, &zenoh] {
            assert!(
                wire.distance_m[i] == http || (wire.distance_m[i].is_nan() && http.is_nan()),
                "{i}"
            );
            if !http.is_nan() {
                assert_eq!(
                    &wire.obstacle_xyz_m[3 * i..3 * i + 3],
                    &xyz(&c["obstacle"]["centre"])[..]
                );
            }
        }
    }
    let path_request = v1::PathCheckRequest {
        session_id: "plan".into(),
        waypoints_xyz_m: [a, b].iter().flatten().copied().collect(),
        radius_m: radius,
        obstacles: v1::Obstacles::Occupied as i32,
    };
    let grpc_path = client
        .check_path(
            "plan",
            &[wire_points[0], wire_points[0]],
            0.1,
            v1::Obstacles::Occupied,
        )
        .await
        .unwrap();
    assert_eq!(grpc_path.length_m, 0.0, "a path of one point twice");
    let zenoh_path = v1::PathCheckResponse::decode(
        zenoh_query(&peer, "seamap/plan/map/check_path", path_request.encode_to_vec())
            .await
            .unwrap()
            .as_slice(),
    )
    .unwrap();
    let grpc_path = client
        .check_path(
            "plan",
            &[a, b].map(|p| seamap_core::geometry::Point::new(p[0], p[1], p[2])),
            radius,
            v1::Obstacles::Occupied,
        )
        .await
        .unwrap();
    assert_eq!(grpc_path, zenoh_path);
    assert!(grpc_path.blocked);
    assert_eq!(
        grpc_path.blocked_along_m,
        check["blocked"]["along_m"].as_f64().unwrap()
    );
    assert_eq!(grpc_path.tube_voxels, tube as u64);
    assert_eq!(grpc_path.unknown_voxels, unknown as u64);
    assert_eq!(
        grpc_path.least_clearance_m,
        check["least_clearance"]["distance_m"].as_f64().unwrap()
    );
    let grid_request = v1::OccupancyGridRequest {
        session_id: "plan".into(),
        z_min_m: 0.0,
        z_max_m: 0.1,
        ..Default::default()
    };
    let grpc_grid = client.occupancy_grid(grid_request.clone()).await.unwrap();
    let zenoh_grid = v1::OccupancyGrid::decode(
        zenoh_query(
            &peer,
            "seamap/plan/map/occupancy_grid",
            grid_request.encode_to_vec(),
        )
        .await
        .unwrap()
        .as_slice(),
    )
    .unwrap();
    assert_eq!(grpc_grid, zenoh_grid);
    let http_grid = http_json(
        &server,
        "GET",
        "/v1/sessions/plan/occupancy_grid?z_min=0&z_max=0.1",
        "",
    );
    let http_data: Vec<u8> = http_grid["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap() as i8 as u8)
        .collect();
    assert_eq!(grpc_grid.data, http_data);
    assert_eq!(
        u64::from(grpc_grid.width),
        http_grid["info"]["width"].as_u64().unwrap()
    );

    // The client's command line says the same.
    let cli = |args: &[&str]| {
        let out = std::process::Command::new(seamap_tests::workspace_binary("seamap"))
            .args(["--server", &server.grpc_url(), "query"])
            .args(args)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap()
    };
    let said = cli(&[
        "path",
        "--session",
        "plan",
        "--radius",
        "0.1",
        "0.3,0.15,0.05",
        "2.9,0.15,0.05",
    ]);
    println!("{said}");
    assert!(
        said.contains(&format!("blocked {:.3} m along", contact)),
        "{said}"
    );
    assert!(
        said.contains(&format!("{unknown} of {tube} tube voxels unknown")),
        "{said}"
    );
    let said = cli(&["clearance", "--session", "plan", "1.0,0.15,0.05"]);
    assert!(
        said.contains(&format!("{:.4} m from", nearest([1.0, 0.15, 0.05]))),
        "{said}"
    );

    // Bad requests are named.
    for (path, body, named) in [
        ("clearance", json!({ "points": [[f64::MAX, 0.0, 0.0]] }), "point"),
        (
            "check_path",
            json!({ "waypoints": [[0.0, 0.0, 0.0]], "radius_m": 0.1 }),
            "waypoints",
        ),
        (
            "check_path",
            json!({ "waypoints": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], "radius_m": -1.0 }),
            "radius",
        ),
    ] {
        let (status, reply) = request(
            server.http,
            "POST",
            &format!("/v1/sessions/plan/{path}"),
            &body.to_string(),
        )
        .unwrap();
        let reply = String::from_utf8_lossy(&reply);
        assert_eq!(status, 400, "{path}: {reply}");
        assert!(reply.contains(named), "{path}: {reply}");
    }
}

/// A copy of a clearance field: each listed voxel's nearest obstacle (`None`: none within
/// the maximum distance), as the watch's `ClearanceChanges` say.
type FieldCopy = HashMap<[i64; 3], Option<[i64; 3]>>;

/// Applies a delta's field changes to `copy`; the version and the entries it carried.
fn apply(copy: &mut FieldCopy, delta: &v1::MapDelta, obstacles: v1::Obstacles) -> (u64, usize) {
    let changes = delta
        .clearance
        .as_ref()
        .unwrap_or_else(|| panic!("delta {} carries no clearance changes", delta.map_version));
    assert_eq!(changes.obstacles, obstacles as i32);
    assert!((changes.max_distance_m - 2.0).abs() < 1e-9);
    if changes.reset {
        copy.clear();
    }
    let triplets = |v: &[i32]| -> Vec<[i64; 3]> {
        assert_eq!(v.len() % 3, 0);
        v.chunks(3)
            .map(|c| [c[0] as i64, c[1] as i64, c[2] as i64])
            .collect()
    };
    let (keys, offsets) = (triplets(&changes.keys), triplets(&changes.obstacle_offsets));
    assert_eq!(keys.len(), offsets.len());
    for (k, o) in keys.iter().zip(&offsets) {
        copy.insert(*k, Some([k[0] + o[0], k[1] + o[1], k[2] + o[2]]));
    }
    let cleared = triplets(&changes.cleared_keys);
    for k in &cleared {
        copy.insert(*k, None);
    }
    (delta.map_version, keys.len() + cleared.len())
}

/// What a copy means, less what an unlisted voxel means anyway: no obstacle near (the
/// field to occupied voxels), or itself the obstacle (occupied or unknown).
fn meaning(copy: &FieldCopy) -> HashMap<[i64; 3], [i64; 3]> {
    copy.iter()
        .filter_map(|(k, o)| o.filter(|o| o != k).map(|o| (*k, o)))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_watcher_keeps_a_copy_of_each_clearance_field() {
    // A 64 KiB backlog, which a watcher that reads nothing while the pass streams overruns.
    let dir = std::env::temp_dir().join(format!("seamap-field-watch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("seamap.toml");
    std::fs::write(&config, "[limits]\nwatch_backlog_bytes = 65536\n").unwrap();
    let server = ServerProcess::start(&["--config", config.to_str().unwrap(), "--log", "warn"]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    tank_session(&mut client, "live", "rov1").await;
    let kinds = [v1::Obstacles::Occupied, v1::Obstacles::OccupiedOrUnknown];
    // One watcher per field, from before the data, each keeping its copy as it goes, and
    // a third of the occupied field that stalls after its first message until the map
    // has settled.
    let release = std::sync::Arc::new(tokio::sync::Notify::new());
    let watchers = [(kinds[0], false), (kinds[1], false), (kinds[0], true)];
    let (versions, copies): (Vec<_>, Vec<_>) = watchers
        .iter()
        .map(|&(obstacles, stalls)| {
            let (version, copy) = (
                std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0)),
                std::sync::Arc::new(std::sync::Mutex::new((FieldCopy::new(), 0usize, 0usize))),
            );
            let (v, c, mut client, url) = (version.clone(), copy.clone(), client.clone(), server.grpc_url());
            let release = release.clone();
            tokio::spawn(async move {
                let mut stream = if stalls {
                    // HTTP/2's default 64 kB window, so that what it leaves unread stays
                    // in the server's queue.
                    let channel = tonic::transport::Endpoint::from_shared(url)
                        .unwrap()
                        .connect()
                        .await
                        .unwrap();
                    v1::map_client::MapClient::new(channel)
                        .max_decoding_message_size(256 << 20)
                        .watch(v1::WatchRequest {
                            session_id: "live".into(),
                            clearance: true,
                            clearance_obstacles: obstacles as i32,
                            ..Default::default()
                        })
                        .await
                        .unwrap()
                        .into_inner()
                } else {
                    client.watch_clearance("live", obstacles).await.unwrap()
                };
                // Until the server goes at the test's end (an error before that fails
                // the wait below).
                while let Ok(Some(delta)) = stream.message().await {
                    let first = {
                        let mut guard = c.lock().unwrap();
                        let (version, entries) = apply(&mut guard.0, &delta, obstacles);
                        guard.1 += entries;
                        guard.2 += usize::from(delta.reset);
                        v.store(version, std::sync::atomic::Ordering::SeqCst);
                        guard.2 == 1 && delta.reset
                    };
                    if stalls && first {
                        release.notified().await;
                    }
                }
            });
            (version, copy)
        })
        .unzip();
    stream_and_settle(&client, &server, "live", "rov1", 6.0).await;
    release.notify_one();
    let version = http_json(&server, "GET", "/v1/sessions/live/statistics", "")["map_version"]
        .as_u64()
        .unwrap();
    assert!(version > 3);
    wait_until(
        &format!("the watchers reaching {version}"),
        std::time::Duration::from_secs(60),
        || {
            std::future::ready(
                versions
                    .iter()
                    .all(|v| v.load(std::sync::atomic::Ordering::SeqCst) == version),
            )
        },
    )
    .await;
    // A new watch starts with the whole field at that version: the copies equal it.
    for ((obstacles, stalls), copy) in watchers.iter().zip(&copies) {
        let mut fresh = client.watch_clearance("live", *obstacles).await.unwrap();
        let first = fresh.message().await.unwrap().unwrap();
        assert!(first.reset && first.clearance.as_ref().unwrap().reset);
        let mut whole = FieldCopy::new();
        assert_eq!(apply(&mut whole, &first, *obstacles).0, version);
        let (copy, entries, resets) = &*copy.lock().unwrap();
        let (kept, now) = (meaning(copy), meaning(&whole));
        println!(
            "{obstacles:?}{}: {} entries carried live in {resets} resets and the deltas, the copy means {} voxels, the whole field {}",
            if *stalls { ", stalled" } else { "" },
            entries,
            kept.len(),
            now.len()
        );
        if *stalls {
            assert!(*resets >= 2, "the stalled watcher got no reset after its first");
        }
        assert!(now.len() > 10_000, "{obstacles:?}");
        assert!(kept == now, "{obstacles:?}: the copy differs from the field");
    }
    // A field kind the proto does not have is refused, named.
    let channel = tonic::transport::Endpoint::from_shared(server.grpc_url())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let refused = v1::map_client::MapClient::new(channel)
        .watch(v1::WatchRequest {
            session_id: "live".into(),
            clearance: true,
            clearance_obstacles: 7,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::InvalidArgument);
    assert!(refused.message().contains("clearance_obstacles"), "{refused}");
    // And the copy of the field to occupied voxels is right: at random voxels around the
    // balls, its distance equals a brute-force search of the occupied voxels.
    let whole = json!({ "min": [-1e6, -1e6, -1e6], "max": [1e6, 1e6, 1e6], "states": ["occupied"] });
    let map = http_json(&server, "POST", "/v1/sessions/live/box", &whole.to_string());
    assert_eq!(map["map_version"], version);
    let occupied: Vec<[i64; 3]> = map["voxels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| key(xyz(&v["centre"])))
        .collect();
    let copy: HashMap<[i64; 3], [i64; 3]> = copies[0]
        .lock()
        .unwrap()
        .0
        .iter()
        .filter_map(|(k, o)| o.map(|o| (*k, o)))
        .collect();
    let mut rng = SeededRng::new(99);
    let mut uniform = || rng.uniform();
    let mut within = 0;
    for _ in 0..3000 {
        let k = key([
            0.2 + 3.0 * uniform(),
            -1.2 + 2.4 * uniform(),
            -0.6 + 1.0 * uniform(),
        ]);
        let brute = occupied
            .iter()
            .map(|o| dist(centre(k), centre(*o)))
            .fold(f64::INFINITY, f64::min);
        match copy.get(&k) {
            Some(o) => {
                within += 1;
                assert!((dist(centre(k), centre(*o)) - brute).abs() < 1e-9, "{k:?}");
            }
            None => assert!(
                brute > 2.0 + 1e-9,
                "{k:?}: unlisted, but {brute} m from an obstacle"
            ),
        }
    }
    assert!(within > 2000, "{within}");
    std::fs::remove_dir_all(&dir).unwrap();
}
