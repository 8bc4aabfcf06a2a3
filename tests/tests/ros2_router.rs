//! ROS 2 as a robot runs it: rmw_zenoh's router (`rmw_zenohd` with rmw_zenoh's own router
//! configuration) in between, robot nodes opened with rmw_zenoh's own session
//! configuration (listening on localhost only, dialling only greater Zenoh ids), and
//! seamap started as docs/ros2.md says: a Zenoh client of the router. One node is as a
//! node on another host behind the robot's router is: it listens nowhere, so nothing can
//! dial it, and it cannot dial seamap (a client). Every message of both arrives through
//! the router, and the maps are the maps of the same values streamed over gRPC.

use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::ros2_fixtures::{
    bag_map, binding, bound_session, closed_map, fixtures, map_of, python_json, seamap,
};
use seamap_core::mapping::{VoxelEstimate, VoxelKey};
use seamap_tests::{RmwZenohRouter, ServerProcess, python, rmw_zenoh_config, wait_until_blocking};

/// A ROS 2 node's environment, as rmw_zenoh reads it: its session configuration file and
/// overrides.
fn as_a_node(command: &mut Command, overrides: &str) {
    command.env(
        "ZENOH_SESSION_CONFIG_URI",
        rmw_zenoh_config("DEFAULT_RMW_ZENOH_SESSION_CONFIG.json5"),
    );
    command.env("ZENOH_CONFIG_OVERRIDE", overrides);
}

/// seamap-server as docs/ros2.md starts it: a Zenoh client of the robot's router; its
/// sessions in `data` (durable) or in memory.
fn client_of(router: &RmwZenohRouter, data: Option<&Path>) -> ServerProcess {
    let args = [
        "--zenoh-mode",
        "client",
        "--zenoh-connect",
        &router.endpoint,
        "--log",
        "warn",
    ];
    match data {
        Some(dir) => ServerProcess::start_durable(dir, &args),
        None => ServerProcess::start(&args),
    }
}

fn script(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("python").join(name)
}

/// The ROS graph's liveliness tokens on `domain`, as `ros2 node info` reads them: a
/// node's session (rmw_zenoh's configuration) asking the router.
fn ros_graph(router: &str, domain: u32) -> Vec<String> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let mut config =
            zenoh::Config::from_file(rmw_zenoh_config("DEFAULT_RMW_ZENOH_SESSION_CONFIG.json5")).unwrap();
        config
            .insert_json5("connect/endpoints", &format!("[{router:?}]"))
            .unwrap();
        let session = zenoh::open(config).await.unwrap();
        let replies = session
            .liveliness()
            .get(format!("@ros2_lv/{domain}/**"))
            .await
            .unwrap();
        let mut tokens = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                tokens.push(sample.key_expr().to_string());
            }
        }
        session.close().await.unwrap();
        tokens
    })
}

/// The JSON line a listener prints, and the listener (still holding on with `--hold`).
fn listen(
    router: &str,
    session: &str,
    out: &Path,
    extra: &[&str],
) -> (serde_json::Value, std::process::Child) {
    listen_as("jazzy", router, session, out, extra)
}

/// [`listen`] as a node of the ROS 2 distribution `distro`.
fn listen_as(
    distro: &str,
    router: &str,
    session: &str,
    out: &Path,
    extra: &[&str],
) -> (serde_json::Value, std::process::Child) {
    let mut command = Command::new(python());
    as_a_node(&mut command, "");
    command.env("ROS_DISTRO", distro);
    let mut child = command
        .arg(script("rmw_zenoh_map.py"))
        .arg(router)
        .arg(session)
        .arg(out)
        .args(extra)
        .stdout(Stdio::piped())
        .spawn()
        .expect("python runs");
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let got = serde_json::from_str(&line).unwrap_or_else(|_| panic!("rmw_zenoh_map.py said {line:?}"));
    (got, child)
}

/// A depth band every session publishes as a grid, as a Nav2 team would bind it.
/// And a slice of the clearance field, as nvblox's planners take one.
const GRID: &str = "[[rmw_zenoh.grids]]\nname = \"nav\"\nz_min = -1.0\nz_max = 1.0\n\
                    [[rmw_zenoh.distance_slices]]\nname = \"mid\"\nz = -0.1\n";

#[test]
fn robot_nodes_behind_rmw_zenohs_router_feed_seamap_and_late_ros_subscribers_get_the_map() {
    let f = fixtures();
    let dir = f.dir.join("router");
    std::fs::create_dir_all(&dir).unwrap();
    let router = RmwZenohRouter::start();
    // docs/ros2.md: a client of the robot's router.
    let server = client_of(&router, None);
    // Two vehicles on two ROS domains: one node as on the robot (Jazzy), one as behind it
    // (Humble: keys and tokens without type hashes, taken exactly so).
    let text = std::fs::read_to_string(binding()).unwrap();
    let sessions = [("near-1", 0, "jazzy"), ("2024-far", 1, "humble")];
    for (session, domain, distro) in sessions {
        let bound = dir.join(format!("binding-{domain}.toml"));
        std::fs::write(
            &bound,
            format!(
                "{text}\n[rmw_zenoh]\ndomain_id = {domain}\ndistro = {distro:?}\ntype_hash = \"exact\"\n{GRID}"
            ),
        )
        .unwrap();
        bound_session(&server, session, &bound);
    }
    // Both publish keep-all, the QoS that makes rmw_zenoh block rather than drop (with
    // the default, keep last 10, a congested moment anywhere on the path drops samples:
    // docs/ros2.md has the figures): the first as fast as seamap takes it, so the
    // router carries seamap's back-pressure to the robot, the second at the pass's pace.
    let nodes: Vec<_> = [
        ("0", "", "0", "jazzy"),
        ("1", "listen/endpoints=[]", "1", "humble"),
    ]
    .into_iter()
    .map(|(domain, overrides, speed, distro)| {
        let mut node = Command::new(python());
        as_a_node(&mut node, overrides);
        node.env("ROS_DISTRO", distro);
        node.arg(script("rmw_zenoh_node.py"))
            .arg(&f.zstd)
            .arg(&router.endpoint)
            .arg(domain)
            .args(["--qos", "keep-all", "--speed", speed])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("python runs")
    })
    .collect();
    let played: Vec<serde_json::Value> = nodes
        .into_iter()
        .map(|node| {
            let output = node.wait_with_output().unwrap();
            assert!(
                output.status.success(),
                "rmw_zenoh_node.py failed: {}",
                String::from_utf8_lossy(&output.stderr)
            );
            serde_json::from_slice(&output.stdout).unwrap()
        })
        .collect();
    let topics = &f.written["topics"];
    let items = f.written["messages"].as_u64().unwrap() - topics["/rov1/camera/mask"].as_u64().unwrap();
    for ((session, _, _), played) in sessions.iter().zip(&played) {
        assert_eq!(played["published"], f.written["messages"]);
        wait_until_blocking(
            &format!("{session}: every item arriving ({items} sent)"),
            Duration::from_secs(60),
            || {
                let (shown, _) = seamap(Some(&server), &["session", "show", session]);
                shown.contains(&format!("received={items} "))
            },
        );
    }

    // seamap on the ROS graph, as `ros2 node info /seamap` lists it.
    let graph = ros_graph(&router.endpoint, 0);
    let of_seamap: Vec<&String> = graph.iter().filter(|t| t.contains("/%/%/seamap")).collect();
    assert!(
        of_seamap.iter().any(|t| t.contains("/NN/%/%/seamap")),
        "{graph:#?}"
    );
    for topic in topics.as_object().unwrap().keys().filter(|t| *t != "/tf_static") {
        let mangled = topic.replace('/', "%");
        assert!(
            of_seamap
                .iter()
                .any(|t| t.contains("/MS/") && t.contains(&format!("/{mangled}/"))),
            "no subscription of {topic}: {of_seamap:#?}"
        );
    }
    assert!(
        of_seamap.iter().any(|t| t.contains("/SS/")
            && t.contains("/%seamap%near_1%octomap_binary/octomap_msgs::srv::dds_::GetOctomap_/")),
        "no GetOctomap server: {of_seamap:#?}"
    );
    for topic in ["%seamap%near_1%octomap", "%seamap%near_1%occupied_cloud"] {
        assert!(
            of_seamap.iter().any(|t| t.contains("/MP/")
                && t.contains(&format!("/{topic}/"))
                && t.ends_with("/1:1:1,1:,:,:,,")),
            "no transient-local publisher of {topic}: {of_seamap:#?}"
        );
    }

    // Subscribers that join after the pass, one after another, through the router.
    let (first, mut holding) = listen(
        &router.endpoint,
        "near-1",
        &dir.join("first.bt"),
        &["--hold", "30"],
    );
    for (name, extra) in [("transient local", &[][..]), ("volatile", &["--volatile"][..])] {
        let (later, _) = listen(&router.endpoint, "near-1", &dir.join("later.bt"), extra);
        assert!(
            later["waited_s"].as_f64().unwrap() < 5.0,
            "a {name} subscriber joining after another: {later}"
        );
        // The same map; its sequence number may be a later put of it.
        let map = |got: &serde_json::Value| {
            let mut octomap = got["octomap"].clone();
            octomap["attachment"]["sequence"] = 0.into();
            octomap
        };
        assert_eq!(map(&later), map(&first), "{name}");
        assert_eq!(later["cloud"], first["cloud"], "{name}");
    }
    let _ = holding.kill();
    let _ = holding.wait();
    // The depth band as Nav2's static layer reads it: map_server's 100 / 0 / -1, the
    // grid the planner query gives over gRPC.
    let (ros_grid, _) = listen(
        &router.endpoint,
        "near-1",
        &dir.join("grid.bt"),
        &["--grid", "nav"],
    );
    let grid = &ros_grid["grid"];
    let nav = dir.join("nav");
    let (said, _) = seamap(
        Some(&server),
        &[
            "query",
            "grid",
            "--session",
            "near-1",
            "--z-min=-1",
            "--z-max=1",
            "--out",
            nav.to_str().unwrap(),
        ],
    );
    let pgm = std::fs::read(nav.with_extension("pgm")).unwrap();
    let pixels =
        &pgm[pgm.len() - (grid["width"].as_u64().unwrap() * grid["height"].as_u64().unwrap()) as usize..];
    let count = |shade: u8| pixels.iter().filter(|&&p| p == shade).count();
    let counts = &grid["counts"];
    assert_eq!(
        counts["100"].as_u64().unwrap_or(0) as usize,
        count(0),
        "{ros_grid} / {said}"
    );
    assert_eq!(
        counts["0"].as_u64().unwrap_or(0) as usize,
        count(254),
        "{ros_grid} / {said}"
    );
    assert_eq!(
        counts["-1"].as_u64().unwrap_or(0) as usize,
        count(205),
        "{ros_grid} / {said}"
    );
    assert!(count(0) > 0, "the band holds the disk: {ros_grid} / {said}");
    assert!(
        counts
            .as_object()
            .unwrap()
            .keys()
            .all(|v| ["100", "0", "-1"].contains(&v.as_str())),
        "only map_server's values: {ros_grid}"
    );
    assert!(
        said.contains(&format!(
            "{} × {} cells of {} m from ({}, {})",
            grid["width"],
            grid["height"],
            grid["resolution"].as_f64().unwrap() as f32, // float32 on ROS
            grid["origin"][0],
            grid["origin"][1]
        )),
        "{ros_grid} / {said}"
    );

    // The clearance slice: each point's distance is the planner query's at that point.
    let (slice, _) = listen(
        &router.endpoint,
        "near-1",
        &dir.join("slice.bt"),
        &["--slice", "mid"],
    );
    let slice = &slice["slice"];
    assert!(
        slice["finite"].as_u64().unwrap() > 0,
        "obstacles within reach of the slice: {slice}"
    );
    let sample = slice["sample"].as_array().unwrap();
    let points: Vec<String> = sample
        .iter()
        .map(|p| format!("{},{},{}", p[0], p[1], p[2]))
        .collect();
    let mut args = vec!["query", "clearance", "--session", "near-1", "--"];
    args.extend(points.iter().map(String::as_str));
    let (answer, _) = seamap(Some(&server), &args);
    for (p, line) in sample.iter().zip(answer.lines().skip(1)) {
        match p[3].as_f64() {
            Some(d) => assert!(
                line.split_whitespace().nth(3) == Some(format!("{d:.4}").as_str()),
                "{p:?} vs {line}"
            ),
            None => assert!(line.contains("beyond"), "{p:?} vs {line}"),
        }
    }

    // octomap_server's service, as `octomap_saver` calls it: the same tree as the topic.
    let saved_bt = dir.join("saved.bt");
    let get_octomap = |extra: &[&str]| {
        let mut args = vec!["--out", saved_bt.to_str().unwrap()];
        args.extend_from_slice(extra);
        call(
            &router,
            "/seamap/near_1/octomap_binary",
            GET_OCTOMAP,
            serde_json::json!({}),
            &args,
        )
    };
    let saved = get_octomap(&[]);
    assert_eq!(saved["reply"]["sequence"], 1, "{saved}");
    assert_eq!(saved["reply"]["gid_echoed"], true, "{saved}");
    assert_eq!(saved["octomap"]["stamp"], first["stamp"], "{saved}");
    assert_eq!(
        std::fs::read(dir.join("saved.bt")).unwrap(),
        std::fs::read(dir.join("first.bt")).unwrap(),
        "the service's tree is the topic's"
    );
    let refused = get_octomap(&["--no-attachment"]);
    assert!(
        refused["error"]
            .as_str()
            .is_some_and(|e| e.contains("attachment")),
        "{refused}"
    );
    // The map's stamp is the data's: within the bag's span, not the wall clock's now.
    let stamp = &first["stamp"];
    let stamp_ns = stamp["sec"].as_i64().unwrap() * 1_000_000_000 + stamp["nanosec"].as_i64().unwrap();
    let span = &played[0]["span_ns"];
    assert!(
        span[0].as_i64().unwrap() <= stamp_ns && stamp_ns <= span[1].as_i64().unwrap(),
        "stamp {stamp} outside the pass {span}"
    );
    // The domain-1 session's map goes out on domain 1 with Humble's keys, under a valid
    // ROS name, and its tokens carry no type hash.
    let (far, _) = listen_as(
        "humble",
        &router.endpoint,
        "2024-far",
        &dir.join("far.bt"),
        &["1"],
    );
    assert_eq!(far["octomap"]["id"], "OcTree", "{far}");
    let humble = ros_graph(&router.endpoint, 1);
    let of_seamap: Vec<&String> = humble.iter().filter(|t| t.contains("/%/%/seamap/")).collect();
    assert!(
        !of_seamap.is_empty() && of_seamap.iter().all(|t| t.contains("/TypeHashNotSupported/")),
        "{of_seamap:#?}"
    );

    // The maps are the map of the same values (float32 ranges, nanosecond stamps)
    // streamed over gRPC.
    let (_, _, from_twin) = map_of(
        &server,
        &dir,
        "twin",
        &["--recording".into(), f.twin.to_str().unwrap().into()],
    );
    for (session, _, _) in sessions {
        assert!(
            closed_map(&server, &dir, session) == from_twin,
            "{session}: the topics through the router map bit for bit as the twin recording over gRPC"
        );
    }
}

/// A forward-looking point-cloud sensor (a multibeam's or a stereo camera's) on a vehicle
/// crossing the single-disk tank, rendered by casting its beams into the scene: the
/// poses, each cloud's points in the sensor's frame with their confidences, and the
/// same points in the map frame as a KFC1 file holds them. The vehicle keeps its heading
/// and every position, mounting and point lies on a 1/1024 m grid, so that each map-frame
/// point is exactly representable in the file's float32 and the comparison is bit for
/// bit (the pipeline's rotations and interpolation are checked against the definition in
/// its unit tests).
struct CloudPass {
    spec: serde_json::Value,
    keyframes: Vec<seamap_core::formats::kfc::Keyframe>,
    items: usize,
}

fn cloud_pass() -> CloudPass {
    use seamap_core::geometry::Point;
    use seamap_sim::{RayCaster, scene_by_name_or_path};
    let file = scene_by_name_or_path("tank_single_disk").unwrap();
    let caster = RayCaster::new(&file.scene);
    let grid = |v: f64| (v * 1024.0).round() / 1024.0;
    let mount = [0.25, 0.0, -0.125];
    let position = |j: u32| [-0.5 + f64::from(j) / 256.0, -0.25 + f64::from(j) / 512.0, 0.0];
    let (mut poses, mut clouds, mut keyframes) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..=160u32 {
        let t = f64::from(j) / 16.0;
        let p = position(j);
        poses.push(serde_json::json!([t, p[0], p[1], p[2], 1.0, 0.0, 0.0, 0.0]));
        if j % 8 != 4 {
            continue;
        }
        let origin = Point::new(p[0] + mount[0], p[1] + mount[1], p[2] + mount[2]);
        let (mut xyz, mut intensity, mut points) = (Vec::new(), Vec::new(), Vec::new());
        for elevation in (-8..=0).map(|k| f64::from(k * 5).to_radians()) {
            for azimuth in (-10..=10).map(|k| f64::from(k * 4).to_radians()) {
                let d = nalgebra::Vector3::new(
                    elevation.cos() * azimuth.cos(),
                    elevation.cos() * azimuth.sin(),
                    elevation.sin(),
                );
                let Some(hit) = caster.first_hit(&origin, &d).filter(|h| h.distance < 6.0) else {
                    continue;
                };
                let at = origin + d * hit.distance;
                let local = (at - origin).map(grid);
                let confidence = [8.0f32, 16.0, 32.0, 64.0, 16.0][xyz.len() % 5];
                let in_map = origin + local;
                points.push([
                    in_map.x as f32,
                    in_map.y as f32,
                    in_map.z as f32,
                    1.0 / confidence,
                ]);
                xyz.push([local.x, local.y, local.z]);
                intensity.push(confidence);
            }
        }
        keyframes.push(seamap_core::formats::kfc::Keyframe {
            stamp: t,
            origin: [origin.x as f32, origin.y as f32, origin.z as f32],
            points,
        });
        clouds.push(serde_json::json!({"t": t, "xyz": xyz, "intensity": intensity}));
    }
    let items = poses.len() + clouds.len();
    CloudPass {
        spec: serde_json::json!({"mount_xyz": mount, "poses": poses, "clouds": clouds}),
        keyframes,
        items,
    }
}

/// Every known voxel with its whole estimate.
fn voxels(
    snapshot_bytes: &[u8],
) -> Vec<(
    seamap_core::mapping::VoxelKey,
    seamap_core::mapping::VoxelEstimate,
)> {
    use seamap_core::formats::snapshot;
    use seamap_core::mapping::{StateFilter, voxels_sorted};
    let map = snapshot::read(&mut &snapshot_bytes[..])
        .unwrap()
        .restore()
        .unwrap();
    voxels_sorted(map.as_ref(), StateFilter::ALL)
}

/// The cloud pass as a bag (`make_cloud_bag.py`'s output with it) and a binding of its
/// cloud topic with its confidence field, the mounting from /tf_static; the rig's sonars
/// are bound but silent.
fn cloud_bag(
    dir: &Path,
) -> (
    CloudPass,
    std::path::PathBuf,
    std::path::PathBuf,
    serde_json::Value,
) {
    let pass = cloud_pass();
    let spec = dir.join("clouds.json");
    std::fs::write(&spec, pass.spec.to_string()).unwrap();
    let bag = dir.join("clouds.mcap");
    let written = python_json(
        Command::new(python())
            .arg(script("make_cloud_bag.py"))
            .arg(&spec)
            .arg(&bag),
    );
    assert_eq!(written["topics"]["/rov1/multibeam/points"], pass.keyframes.len());
    let binding = dir.join("binding.toml");
    std::fs::write(
        &binding,
        "[horizontal_sonar]\ntopic = \"/rov1/sonar_h/image\"\n\
         [vertical_sonar]\ntopic = \"/rov1/sonar_v/image\"\n\
         [pose]\ntopic = \"/rov1/odometry\"\nframe_id = \"odom\"\nchild_frame_id = \"base_link\"\n\
         [[clouds]]\ntopic = \"/rov1/multibeam/points\"\nframe_id = \"multibeam\"\nconfidence_field = \"intensity\"\n\
         [rmw_zenoh]\ntype_hash = \"exact\"\n",
    )
    .unwrap();
    (pass, bag, binding, written)
}

#[test]
fn point_clouds_through_the_router_map_as_their_points_sent_as_a_keyframe_file() {
    let dir = std::env::temp_dir().join(format!("seamap-ros2-clouds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (pass, bag, binding, written) = cloud_bag(&dir);
    let total: usize = pass.keyframes.iter().map(|k| k.points.len()).sum();
    assert!(total > 1000, "the sensor sees the scene: {total} points");
    // The same points as a keyframe file, mapped without a server.
    let kfc = dir.join("clouds.kfc");
    let mut out = std::fs::File::create(&kfc).unwrap();
    seamap_core::formats::kfc::write(&mut out, &pass.keyframes).unwrap();
    drop(out);
    let reference = dir.join("reference.smap");
    seamap(
        None,
        &["map", kfc.to_str().unwrap(), "--out", reference.to_str().unwrap()],
    );
    let reference = voxels(&std::fs::read(&reference).unwrap());
    assert!(
        reference
            .iter()
            .any(|(_, e)| e.state == seamap_core::mapping::VoxelState::Occupied),
        "the clouds map the disk"
    );

    // Offline: `seamap bag map` of the bag.
    let offline = dir.join("offline.smap");
    bag_map(&bag, &binding, &["--out", offline.to_str().unwrap()]);
    assert!(
        voxels(&std::fs::read(&offline).unwrap()) == reference,
        "bag map of the clouds differs from the keyframe file's map"
    );

    // Live: a robot node behind rmw_zenoh's router publishes the bag; seamap is a client
    // of the router.
    let router = RmwZenohRouter::start();
    let data = dir.join("data");
    let mut server = client_of(&router, Some(&data));
    bound_session(&server, "clouds", &binding);
    let mut node = Command::new(python());
    as_a_node(&mut node, "");
    node.arg(script("rmw_zenoh_node.py"))
        .arg(&bag)
        .arg(&router.endpoint)
        .args(["0", "--qos", "keep-all"]);
    let played = python_json(&mut node);
    assert_eq!(played["published"], written["messages"]);
    let items = pass.items;
    wait_until_blocking(
        &format!("every pose and cloud arriving ({items} sent)"),
        Duration::from_secs(60),
        || {
            let (shown, _) = seamap(Some(&server), &["session", "show", "clouds"]);
            shown.contains(&format!("received={items} "))
        },
    );
    let live = voxels(&closed_map(&server, &dir, "clouds"));
    let (shown, _) = seamap(Some(&server), &["session", "show", "clouds"]);
    println!("{} clouds, {total} points; {shown}", pass.keyframes.len());
    assert!(
        shown.contains(&format!(
            "rejected=0 keyframes=0 sonar_only=0 queue=0 clouds={}",
            pass.keyframes.len()
        )),
        "{shown}"
    );
    assert!(
        live == reference,
        "the clouds through the router map otherwise than the keyframe file: {} voxels against {}",
        live.len(),
        reference.len()
    );

    // Restarted with the session closed, seamap feeds nothing but still publishes the
    // map: its node is on the ROS graph beside the map's publisher.
    let status = server.terminate(Duration::from_secs(30));
    assert!(status.is_some_and(|s| s.success()), "{status:?}");
    let _server = client_of(&router, Some(&data));
    wait_until_blocking(
        "seamap's node and map publisher on the graph after the restart",
        Duration::from_secs(30),
        || {
            let graph = ros_graph(&router.endpoint, 0);
            let ours = |kind: &str| {
                graph
                    .iter()
                    .any(|t| t.contains(kind) && t.contains("/%/%/seamap"))
            };
            ours("/NN/") && ours("/MP/") && !ours("/MS/")
        },
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A session's map now, not closed: its snapshot's voxels.
fn map_now(server: &ServerProcess, dir: &Path, session: &str) -> Vec<(VoxelKey, VoxelEstimate)> {
    let file = dir.join(format!("{session}-now.smap"));
    let out = file.to_str().unwrap();
    seamap(
        Some(server),
        &["export", "--session", session, "--format", "smap", "--out", out],
    );
    voxels(&std::fs::read(&file).unwrap())
}

const GET_OCTOMAP: &str = "octomap_msgs/srv/GetOctomap";
const EMPTY: &str = "std_srvs/srv/Empty";
const BOUNDING_BOX_QUERY: &str = "octomap_msgs/srv/BoundingBoxQuery";
const GET_CLEARANCE: &str = "seamap_msgs/srv/GetClearance";

/// Calls one of a session's services as a ROS 2 client through the router
/// (`rmw_zenoh_service.py`, with `extra` options).
fn call(
    router: &RmwZenohRouter,
    service: &str,
    type_name: &str,
    request: serde_json::Value,
    extra: &[&str],
) -> serde_json::Value {
    let mut client = Command::new(python());
    as_a_node(&mut client, "");
    python_json(
        client
            .arg(script("rmw_zenoh_service.py"))
            .arg(&router.endpoint)
            .arg(service)
            .args(["--type", type_name, "--request", &request.to_string()])
            .args(extra),
    )
}

/// octomap_server's `reset` and `clear_bbx` and seamap's `clearance`, called through
/// rmw_zenoh's router as a ROS 2 client calls them (types and hashes from their interface
/// files), on the map of a vehicle bound with point clouds alone: the clearance is the gRPC query's, value for value; `clear_bbx` forgets exactly
/// the voxels whose centres lie in its box and `reset` every voxel, both durably (a kill -9
/// and a restart keep them); bad requests and a closed session get a service error.
#[test]
fn octomap_servers_services_through_the_router_answer_and_edit_the_map_durably() {
    use seamap_client::SeamapClient;
    use seamap_proto::v1;

    let dir = std::env::temp_dir().join(format!("seamap-ros2-services-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (pass, bag, _, _) = cloud_bag(&dir);
    // A vehicle of point clouds alone: no sonar bound.
    let binding = dir.join("clouds-only.toml");
    std::fs::write(
        &binding,
        "[pose]\ntopic = \"/rov1/odometry\"\nframe_id = \"odom\"\nchild_frame_id = \"base_link\"\n\
         [[clouds]]\ntopic = \"/rov1/multibeam/points\"\nframe_id = \"multibeam\"\nconfidence_field = \"intensity\"\n\
         [rmw_zenoh]\ntype_hash = \"exact\"\n",
    )
    .unwrap();
    let router = RmwZenohRouter::start();
    let data = dir.join("data");
    let mut server = client_of(&router, Some(&data));
    bound_session(&server, "edits", &binding);
    let rig = crate::ros2_fixtures::rig();
    seamap(
        Some(&server),
        &[
            "stream",
            "--bag",
            bag.to_str().unwrap(),
            "--ros2",
            binding.to_str().unwrap(),
            "--rig",
            rig.to_str().unwrap(),
            "--session",
            "edits",
            "--vehicle-id",
            "rov1",
            "--fast",
        ],
    );
    // Each cloud is one insert: the map is whole at the version of their count.
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let clouds = pass.keyframes.len() as u64;
    wait_until_blocking("every cloud in the map", Duration::from_secs(60), || {
        runtime.block_on(async {
            let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
            client.statistics("edits").await.unwrap().map_version == clouds
        })
    });
    // The services' tokens reach the router's graph shortly after the binding.
    let services = [
        ("octomap_binary", "octomap_msgs::srv::dds_::GetOctomap_"),
        ("reset", "std_srvs::srv::dds_::Empty_"),
        ("clear_bbx", "octomap_msgs::srv::dds_::BoundingBoxQuery_"),
        ("clearance", "seamap_msgs::srv::dds_::GetClearance_"),
    ];
    let served = |graph: &[String], (name, dds): (&str, &str)| {
        let service = format!("/%seamap%edits%{name}/{dds}/");
        graph
            .iter()
            .any(|t| t.contains("/SS/") && t.contains("/%/%/seamap/") && t.contains(&service))
    };
    wait_until_blocking(
        "a server of each of seamap's services on the graph",
        Duration::from_secs(30),
        || {
            let graph = ros_graph(&router.endpoint, 0);
            services.iter().all(|s| served(&graph, *s))
        },
    );

    // Clearance: near the mapped surface, in the open and far away, both obstacle kinds.
    let points: Vec<[f64; 3]> = pass.keyframes[2]
        .points
        .iter()
        .step_by(37)
        .map(|p| [f64::from(p[0]) - 0.1, f64::from(p[1]) + 0.05, f64::from(p[2])])
        .chain([[40.0, 40.0, 0.0], [-0.4, -0.2, 0.0]])
        .collect();
    let grpc = |obstacles: v1::Obstacles| {
        runtime.block_on(async {
            let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
            let at: Vec<_> = points
                .iter()
                .map(|p| seamap_core::geometry::Point::new(p[0], p[1], p[2]))
                .collect();
            client.clearance("edits", &at, obstacles).await.unwrap()
        })
    };
    for (kind, obstacles) in [
        (0, v1::Obstacles::Occupied),
        (1, v1::Obstacles::OccupiedOrUnknown),
    ] {
        let ros = call(
            &router,
            "/seamap/edits/clearance",
            GET_CLEARANCE,
            serde_json::json!({"points": points, "obstacles": kind}),
            &[],
        );
        let reference = grpc(obstacles);
        let response = &ros["response"];
        assert_eq!(ros["reply"]["gid_echoed"], true, "{ros}");
        assert_eq!(
            response["map_version"], reference.map_version,
            "one map version: {ros}"
        );
        assert_eq!(response["max_distance"], reference.max_distance_m);
        assert_eq!(response["header"]["frame_id"], "map");
        let nan_as_null = |v: f64| {
            if v.is_nan() {
                serde_json::Value::Null
            } else {
                serde_json::json!(v)
            }
        };
        let triples = |field: &str| -> Vec<serde_json::Value> {
            response[field]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|p| [p["x"].clone(), p["y"].clone(), p["z"].clone()])
                .collect()
        };
        let expected = |column: &[f64]| column.iter().map(|&v| nan_as_null(v)).collect::<Vec<_>>();
        assert_eq!(
            response["distances"].as_array().unwrap(),
            &expected(&reference.distance_m),
            "obstacles {kind}"
        );
        assert_eq!(triples("nearest_obstacles"), expected(&reference.obstacle_xyz_m));
        assert_eq!(triples("gradients"), expected(&reference.gradient));
        // Far away nothing is within reach of an obstacle, or (unknown counting) the point
        // is in one.
        let (distances, far) = (&reference.distance_m, points.len() - 2);
        assert!(distances.iter().any(|d| *d > 0.0), "{distances:?}");
        match obstacles {
            v1::Obstacles::Occupied => assert!(distances[far].is_nan(), "{distances:?}"),
            _ => assert_eq!(distances[far], 0.0, "{distances:?}"),
        }
    }
    let refused = call(
        &router,
        "/seamap/edits/clearance",
        GET_CLEARANCE,
        serde_json::json!({"points": [[0, 0, 0]], "obstacles": 7}),
        &[],
    );
    assert!(
        refused["error"].as_str().is_some_and(|e| e.contains("obstacles")),
        "{refused}"
    );

    // clear_bbx: exactly the voxels whose centres lie in the box are forgotten.
    let before = map_now(&server, &dir, "edits");
    let (min, max) = ([-1.0, -1.0, -0.3], [0.6, 0.0, 0.4]);
    let resolution = seamap_core::mapping::GpParams::tank().resolution;
    let inside = |k: &VoxelKey| {
        let c = [k.x, k.y, k.z].map(|i| (f64::from(i) + 0.5) * resolution);
        (0..3).all(|a| min[a] <= c[a] && c[a] <= max[a])
    };
    let kept: Vec<_> = before.iter().filter(|(k, _)| !inside(k)).cloned().collect();
    assert!(
        kept.len() < before.len() && !kept.is_empty(),
        "the box cuts the map"
    );
    let inverted = call(
        &router,
        "/seamap/edits/clear_bbx",
        BOUNDING_BOX_QUERY,
        serde_json::json!({"min": max, "max": min}),
        &[],
    );
    assert!(
        inverted["error"]
            .as_str()
            .is_some_and(|e| e.contains("must not exceed max")),
        "{inverted}"
    );
    let cleared = call(
        &router,
        "/seamap/edits/clear_bbx",
        BOUNDING_BOX_QUERY,
        serde_json::json!({"min": min, "max": max}),
        &[],
    );
    assert_eq!(cleared["reply"]["gid_echoed"], true, "{cleared}");
    assert!(
        map_now(&server, &dir, "edits") == kept,
        "clear_bbx forgot other voxels than its box's"
    );

    // Durable: killed and restarted, the session comes back with the box cleared.
    server.kill();
    let mut server = client_of(&router, Some(&data));
    assert!(
        map_now(&server, &dir, "edits") == kept,
        "the cleared box did not survive a kill -9"
    );

    // reset forgets everything, and survives a restart too; a closed session refuses it.
    let reset = call(&router, "/seamap/edits/reset", EMPTY, serde_json::json!({}), &[]);
    assert_eq!(reset["reply"]["sequence"], 1, "{reset}");
    assert!(map_now(&server, &dir, "edits").is_empty());
    let status = server.terminate(Duration::from_secs(30));
    assert!(status.is_some_and(|s| s.success()), "{status:?}");
    let server = client_of(&router, Some(&data));
    assert!(
        map_now(&server, &dir, "edits").is_empty(),
        "the reset did not survive a restart"
    );
    seamap(Some(&server), &["session", "close", "edits"]);
    let closed = call(&router, "/seamap/edits/reset", EMPTY, serde_json::json!({}), &[]);
    assert!(
        closed["error"].as_str().is_some_and(|e| e.contains("closed")),
        "{closed}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
