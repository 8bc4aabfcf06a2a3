//! The `seamap` binary as a user runs it: `demo` and `map`; and how it words errors.

use std::process::Command;

fn seamap(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_seamap"))
        .args(args)
        .output()
        .expect("seamap runs")
}

#[test]
fn fuse_runs_the_built_in_pass_and_writes_keyframes() {
    let dir = std::env::temp_dir().join(format!("seamap-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let kfc = dir.join("demo.kfc");
    let out = seamap(&["fuse", "--seconds", "2", "--kfc", kfc.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("frame_sets=20 "), "{stdout}");
    assert!(stdout.contains("StereoSonar: "), "{stdout}");
    let bytes = std::fs::read(&kfc).unwrap();
    assert_eq!(&bytes[..4], b"KFC1");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bad_rig_file_is_refused_with_the_field_named() {
    let dir = std::env::temp_dir().join(format!("seamap-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rig = dir.join("bad.toml");
    let text = include_str!("../../deploy/rigs/tank.toml").replace("fy = 560.0", "fy = 0.0");
    std::fs::write(&rig, text).unwrap();
    let out = seamap(&["fuse", "--rig", rig.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("camera.fy"), "{stderr}");
    let out = seamap(&["fuse", "--params", "lake"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("preset"));
    // With backtraces asked for, as on many developers' machines: the error chain alone.
    let out = Command::new(env!("CARGO_BIN_EXE_seamap"))
        .args(["fuse", "--rig", rig.to_str().unwrap()])
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.starts_with("error: ") && stderr.contains("camera.fy"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn maps_a_kfc_file_with_every_backend_and_exports() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("map-cli");
    std::fs::create_dir_all(&dir).unwrap();
    let kfc = dir.join("pass.kfc");
    assert!(
        seamap(&["fuse", "--seconds", "1.5", "--kfc", kfc.to_str().unwrap()])
            .status
            .success()
    );
    for (backend, out) in [("gpc", "map.bt"), ("gp", "map.ply"), ("logodds", "map.smap")] {
        let out_path = dir.join(out);
        let run = seamap(&[
            "map",
            kfc.to_str().unwrap(),
            "--backend",
            backend,
            "--out",
            out_path.to_str().unwrap(),
        ]);
        let stdout = String::from_utf8_lossy(&run.stdout);
        assert!(
            run.status.success(),
            "{backend}: {stdout}{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let line = stdout.lines().next().unwrap();
        for key in [
            "keyframes=",
            " points=",
            " mean_ms=",
            " median_ms=",
            " total_s=",
            " occupied=",
        ] {
            assert!(line.contains(key), "{backend}: {line}");
        }
        let occupied: usize = line
            .split(" occupied=")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(occupied > 50, "{backend}: {line}");
        assert!(std::fs::metadata(&out_path).unwrap().len() > 100);
    }
}

#[test]
fn bad_arguments_are_refused_clearly() {
    let out = seamap(&["map", "/nonexistent.kfc"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.kfc"));
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let junk = dir.join("junk.kfc");
    std::fs::write(&junk, b"KFC2\0\0\0\0").unwrap();
    let out = seamap(&["map", junk.to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("bad magic"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = seamap(&["map", junk.to_str().unwrap(), "--out", "map.xyz"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown export format"));
    // `eval --alpha SS,S,E`: three positive numbers, and only for local runs.
    for (alpha, named) in [
        ("20,1", "three values SS,S,E expected, got 2"),
        ("20,one,0.5", "`one`"),
        ("20,-1,0.5", "alpha_s"),
    ] {
        let out = seamap(&["eval", "--alpha", alpha]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && stderr.contains(named),
            "{alpha}: {stderr}"
        );
    }
    let out = seamap(&["--server", "http://127.0.0.1:9", "eval", "--alpha", "20,2,1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--alpha runs locally only"), "{stderr}");
}

#[test]
fn eval_runs_the_five_methods_and_writes_results() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("eval-cli");
    let out = seamap(&[
        "eval",
        "--scene",
        "tank_single_disk",
        "--seconds",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for label in [
        "| GPC SS RGB |",
        "| GP SS RGB |",
        "| Octo SS RGB |",
        "| GP S RGB |",
        "| GP SS |",
    ] {
        assert!(stdout.contains(label), "{stdout}");
    }
    let json = std::fs::read_to_string(dir.join("results.json")).unwrap();
    assert!(
        json.contains("\"scene\": \"tank_single_disk\"") && json.contains("\"inlier_distance_m\": 0.05"),
        "{json}"
    );
    assert_eq!(json.matches("\"method\":").count(), 5);
    for slug in ["gpc-ss-rgb", "gp-ss-rgb", "octo-ss-rgb", "gp-s-rgb", "gp-ss"] {
        for ext in ["bt", "ply", "kfc"] {
            assert!(dir.join(format!("{slug}.{ext}")).exists(), "{slug}.{ext}");
        }
    }
}

// How `seamap` words an error (`error: {}` on stderr); tests/tests/cli_service.rs checks
// the binary against a real server's refusal.
mod error_text {
    use seamap_client::error_text::error_text;

    #[test]
    fn a_server_refusal_reads_as_its_message_and_code() {
        let refused = anyhow::Error::from(tonic::Status::not_found("no session \"nosuch\""));
        assert_eq!(error_text(&refused), r#"no session "nosuch" (not found)"#);
    }

    #[test]
    fn a_refusal_under_context_keeps_the_context_first() {
        let refused = anyhow::Error::from(tonic::Status::failed_precondition("session \"a\" is closed"))
            .context("registering rov1");
        assert_eq!(
            error_text(&refused),
            r#"registering rov1: session "a" is closed (failed precondition)"#
        );
    }

    #[test]
    fn an_unknown_code_is_left_unsaid() {
        let unknown = anyhow::Error::from(tonic::Status::unknown("the stream broke"));
        assert_eq!(error_text(&unknown), "the stream broke");
    }

    #[test]
    fn a_status_without_a_message_reads_as_its_code() {
        let bare = anyhow::Error::from(tonic::Status::unavailable(""));
        assert_eq!(error_text(&bare), tonic::Code::Unavailable.description());
    }

    #[test]
    fn a_status_made_from_an_error_names_that_error_once() {
        let io = std::io::Error::new(std::io::ErrorKind::ConnectionRefused, "connection refused");
        let status = tonic::Status::from_error(Box::new(io));
        assert!(std::error::Error::source(&status).is_some());
        assert_eq!(error_text(&anyhow::Error::from(status)), "connection refused");
    }

    #[test]
    fn other_errors_read_as_anyhow_chains_them() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let error = anyhow::Error::from(io).context("reading rig.toml");
        assert_eq!(error_text(&error), format!("{error:#}"));
        assert_eq!(error_text(&error), "reading rig.toml: No such file or directory");
    }
}
