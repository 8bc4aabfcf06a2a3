//! The 2-D occupancy grid of a depth band against the real server: its JSON (the layout
//! of `nav_msgs/OccupancyGrid`) equals the highest probability of each column of a box
//! query, and the map-server pair (YAML + PGM, and the PNG) read by Python as Nav2's
//! map_server reads them (PyYAML and Pillow) has the grid's origin and resolution, a
//! ball's face in its cell, and each cell's class.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use seamap_client::SeamapClient;
use seamap_client::http::request;
use seamap_tests::{ServerProcess, http_json, python, stream_and_settle, tank_session};
use serde_json::{Value, json};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_depth_band_becomes_a_grid_map_server_reads() {
    let server = ServerProcess::start(&["--no-zenoh", "--log", "warn"]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    tank_session(&mut client, "grid", "rov1").await;
    stream_and_settle(&client, &server, "grid", "rov1", 6.0).await;

    // The band of the nearest ball's equator (`Scene::demo`: r = 0.12 m at (1.6, 0.15,
    // 0.05), its face to the vehicle at x = 1.48).
    let (z_min, z_max) = (0.0, 0.1);
    let grid = http_json(
        &server,
        "GET",
        &format!("/v1/sessions/grid/occupancy_grid?z_min={z_min}&z_max={z_max}"),
        "",
    );
    let info = &grid["info"];
    let (res, width, height) = (
        info["resolution"].as_f64().unwrap(),
        info["width"].as_u64().unwrap() as usize,
        info["height"].as_u64().unwrap() as usize,
    );
    let origin = [
        info["origin"]["position"]["x"].as_f64().unwrap(),
        info["origin"]["position"]["y"].as_f64().unwrap(),
    ];
    let data: Vec<i64> = grid["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    assert_eq!(res, 0.025);
    assert_eq!(data.len(), width * height);
    println!(
        "grid {width} × {height} at {origin:?}, version {}",
        grid["map_version"]
    );

    // Each column's highest probability, from a box query of the band.
    let band = json!({
        "min": [-1e6, -1e6, z_min], "max": [1e6, 1e6, z_max],
        "states": ["occupied", "free", "unknown"],
    });
    let voxels = http_json(&server, "POST", "/v1/sessions/grid/box", &band.to_string());
    assert_eq!(voxels["map_version"], grid["map_version"]);
    // The box holds the voxels it touches; the band, those whose centre it holds.
    let in_band: Vec<&Value> = voxels["voxels"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| (z_min..=z_max).contains(&v["centre"][2].as_f64().unwrap()))
        .collect();
    let cell_of = |v: &Value| {
        let c = v["centre"].as_array().unwrap();
        let col = ((c[0].as_f64().unwrap() - origin[0]) / res).floor();
        let row = ((c[1].as_f64().unwrap() - origin[1]) / res).floor();
        assert!(
            col >= 0.0 && row >= 0.0 && col < width as f64 && row < height as f64,
            "{v} is outside the grid"
        );
        (col as usize, row as usize)
    };
    let mut highest: HashMap<(usize, usize), f64> = HashMap::new();
    for v in &in_band {
        let p = v["probability"].as_f64().unwrap();
        let e = highest.entry(cell_of(v)).or_insert(p);
        *e = e.max(p);
    }
    for row in 0..height {
        for col in 0..width {
            let want = highest
                .get(&(col, row))
                .map_or(-1, |p| (p * 100.0).round() as i64);
            assert_eq!(data[row * width + col], want, "cell ({col}, {row})");
        }
    }

    // The map-server pair, and the PNG.
    let dir = std::env::temp_dir().join(format!("seamap-grid-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let query = format!("z_min={z_min}&z_max={z_max}");
    for (format, file) in [("pgm", "band.pgm"), ("png", "band.png")] {
        let (status, body) = request(
            server.http,
            "GET",
            &format!("/v1/sessions/grid/occupancy_grid?{query}&format={format}"),
            "",
        )
        .unwrap();
        assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
        std::fs::write(dir.join(file), body).unwrap();
        let (status, yaml) = request(
            server.http,
            "GET",
            &format!("/v1/sessions/grid/occupancy_grid?{query}&format=yaml&image={file}"),
            "",
        )
        .unwrap();
        assert_eq!(status, 200);
        std::fs::write(dir.join(format!("{format}.yaml")), yaml).unwrap();
    }
    let read = |yaml: &str| -> Value {
        let out = Command::new(python())
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("python/read_nav2_map.py"))
            .arg(dir.join(yaml))
            .args(["1.47,0.15", "1.48,0.15", "1.49,0.15", "1.5,0.15", "0.8,0.15"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let pgm = read("pgm.yaml");
    let png = read("png.yaml");
    assert_eq!(pgm["yaml"]["resolution"], res);
    assert_eq!(pgm["yaml"]["origin"], json!([origin[0], origin[1], 0.0]));
    assert_eq!(pgm["yaml"]["mode"], "trinary");
    assert_eq!(
        (
            pgm["width"].as_u64().unwrap() as usize,
            pgm["height"].as_u64().unwrap() as usize
        ),
        (width, height)
    );
    assert_eq!(pgm["cells"], png["cells"], "the PGM and the PNG differ");
    assert_eq!(png["format"], "PNG");
    // The ball's face, occupied; the water the vehicle looked through, free.
    println!("points: {}", pgm["points"]);
    let face = pgm["points"].as_array().unwrap()[..4]
        .iter()
        .find(|p| p["value"] == 100)
        .unwrap_or_else(|| panic!("no occupied cell on the ball's face: {}", pgm["points"]));
    let cell = face["row"].as_u64().unwrap() as usize * width + face["col"].as_u64().unwrap() as usize;
    assert!(data[cell] >= 70, "the face's cell holds {}", data[cell]);
    assert_eq!(pgm["points"][4]["value"], 0, "{}", pgm["points"][4]);
    // Every cell's class: occupied where the grid's column has an occupied voxel.
    let occupied: Vec<bool> = pgm["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v == 100)
        .collect();
    let mut states: HashMap<(usize, usize), Vec<String>> = HashMap::new();
    for v in &in_band {
        states
            .entry(cell_of(v))
            .or_default()
            .push(v["state"].as_str().unwrap().to_owned());
    }
    for row in 0..height {
        for col in 0..width {
            let any = states
                .get(&(col, row))
                .is_some_and(|s| s.iter().any(|s| s == "occupied"));
            assert_eq!(occupied[row * width + col], any, "cell ({col}, {row})");
        }
    }

    // The client writes the same pair from gRPC.
    let out = Command::new(seamap_tests::workspace_binary("seamap"))
        .args([
            "--server",
            &server.grpc_url(),
            "query",
            "grid",
            "--session",
            "grid",
        ])
        .args(["--z-min", &z_min.to_string(), "--z-max", &z_max.to_string()])
        .arg("--out")
        .arg(dir.join("cli"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cli = read("cli.yaml");
    assert_eq!(cli["cells"], pgm["cells"]);
    assert_eq!(
        cli["yaml"],
        pgm["yaml"]
            .as_object()
            .map(|o| {
                let mut o = o.clone();
                o.insert("image".into(), json!("cli.pgm"));
                Value::Object(o)
            })
            .unwrap()
    );

    // Bad requests are named.
    for (query, named) in [
        ("z_min=0&z_max=-1", "z_max"),
        ("z_min=-0.5&z_max=0&resolution=0.03", "resolution"),
        ("z_min=-0.5&z_max=0&format=tiff", "format"),
        ("z_min=-0.5&z_max=0&area=1,2,3", "area"),
        ("z_min=5&z_max=6", "area"),
    ] {
        let (status, body) = request(
            server.http,
            "GET",
            &format!("/v1/sessions/grid/occupancy_grid?{query}"),
            "",
        )
        .unwrap();
        let body = String::from_utf8_lossy(&body);
        assert_eq!(status, 400, "{query}: {body}");
        assert!(body.contains(named), "{query}: {body}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
