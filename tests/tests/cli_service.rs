//! The `seamap` CLI against the real server: sessions, a recorded pass streamed, queries,
//! export, watch, and `eval --server` giving the same table as the local `eval`, with the
//! vehicle's masks and with server-side segmentation; and how it words a server's refusal.

use std::process::Command;

use seamap_tests::{ServerProcess, eval_tables, short_tank_scene, test_models, workspace_binary};

fn seamap(server: &ServerProcess, args: &[&str]) -> String {
    let out = Command::new(workspace_binary("seamap"))
        .args(["--server", &server.grpc_url()])
        .args(args)
        .output()
        .expect("seamap runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "seamap {args:?} failed:\n{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn the_cli_drives_a_server_from_session_to_export_and_eval_agrees_with_the_local_run() {
    let dir = std::env::temp_dir().join(format!("seamap-cli-service-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = short_tank_scene(&dir, 6.0);
    let scene = scene.to_str().unwrap();
    let server = ServerProcess::start(&["--no-zenoh", "--log", "warn"]);

    let created = seamap(
        &server,
        &["session", "create", "--id", "cli", "--method", "gpc-ss-rgb"],
    );
    assert!(
        created.starts_with("cli  open  method=gpc-ss-rgb preset=tank"),
        "{created}"
    );
    let recording = dir.join("short.smrec");
    let recording = recording.to_str().unwrap();
    seamap(
        &server,
        &["sim", "--scene", scene, "--out", recording, "--masks-only"],
    );
    let streamed = seamap(
        &server,
        &[
            "stream",
            "--session",
            "cli",
            "--recording",
            recording,
            "--register",
            "--fast",
        ],
    );
    assert!(streamed.contains(", rejected 0,"), "{streamed}");
    let closed = seamap(&server, &["session", "close", "cli"]);
    assert!(closed.starts_with("cli  closed"), "{closed}");
    assert!(closed.contains("vehicle rov1 rig=tank"), "{closed}");

    let stats = seamap(&server, &["query", "stats", "--session", "cli"]);
    assert!(stats.contains("occupied"), "{stats}");
    let boxed = seamap(
        &server,
        &[
            "query",
            "box",
            "--session",
            "cli",
            "--min",
            "1.7,-0.3,-0.95",
            "--max",
            "2.3,0.3,-0.19",
        ],
    );
    let first = boxed
        .lines()
        .nth(1)
        .expect("at least one occupied voxel on the disk");
    assert!(first.ends_with(" occupied"), "{boxed}");
    let xyz: Vec<&str> = first.split(' ').take(3).collect();
    let point = seamap(&server, &["query", "point", "--session", "cli", &xyz.join(",")]);
    assert!(point.lines().nth(1).unwrap().ends_with(" occupied"), "{point}");
    let ray = seamap(
        &server,
        &[
            "query",
            "ray",
            "--session",
            "cli",
            "--origin",
            "0,0,0",
            "--direction",
            &xyz.join(","),
            "--max-range",
            "4",
        ],
    );
    assert!(ray.contains(": hit at "), "{ray}");

    let bt = dir.join("cli.bt");
    seamap(
        &server,
        &[
            "export",
            "--session",
            "cli",
            "--format",
            "bt",
            "--out",
            bt.to_str().unwrap(),
        ],
    );
    assert!(
        std::fs::read(&bt)
            .unwrap()
            .starts_with(b"# Octomap OcTree binary file")
    );
    // From version 0 the history replays every insert; from a version never seen (the
    // map's future) the watcher gets the whole map as a reset.
    let watched = seamap(&server, &["watch", "--session", "cli", "--count", "2"]);
    assert!(
        watched.starts_with("version 1: ") && watched.contains("\nversion 2: "),
        "{watched}"
    );
    let watched = seamap(
        &server,
        &["watch", "--session", "cli", "--from", "100000", "--count", "1"],
    );
    assert!(watched.contains(" (reset): "), "{watched}");

    // The five methods through the service score exactly as the offline run.
    // Each method's row of the scores table (the first), all but the timing, and then
    // of the per-object completeness table, if any.
    let table = |text: &str| -> Vec<String> {
        let mut tables = eval_tables(text).into_iter();
        let scores: Vec<String> = tables
            .next()
            .unwrap_or_default()
            .iter()
            .map(|l| l.rsplit_once(" | ").unwrap().0.to_owned())
            .collect();
        assert_eq!(scores.len(), 5, "{text}");
        scores
            .into_iter()
            .chain(tables.next().unwrap_or_default().into_iter().map(str::to_owned))
            .collect()
    };
    let local_eval = |extra: &[&str]| {
        String::from_utf8_lossy(
            &Command::new(workspace_binary("seamap"))
                .args(["eval", "--scene", scene])
                .args(extra)
                .output()
                .unwrap()
                .stdout,
        )
        .into_owned()
    };
    let remote = seamap(&server, &["eval", "--scene", scene]);
    let local = local_eval(&[]);
    assert_eq!(
        table(&remote),
        table(&local),
        "remote:\n{remote}\nlocal:\n{local}"
    );
    // And with the test model segmenting the colour images: on the server's sessions (the
    // frames sent without masks) as offline.
    let model = format!("onnx:{}", test_models().join("yolo-seg-fixed.onnx").display());
    let remote = seamap(&server, &["eval", "--scene", scene, "--segmentation", &model]);
    let local = local_eval(&["--segmentation", &model]);
    assert_eq!(
        table(&remote),
        table(&local),
        "remote:\n{remote}\nlocal:\n{local}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_refusal_prints_as_the_servers_message_and_its_code() {
    let server = ServerProcess::start(&["--no-zenoh", "--log", "warn"]);
    let out = Command::new(workspace_binary("seamap"))
        .args(["--server", &server.grpc_url(), "session", "show", "nosuch"])
        .output()
        .expect("seamap runs");
    assert!(!out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stderr),
        "error: no session \"nosuch\" (not found)\n"
    );
}
