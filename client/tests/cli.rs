//! The `seamap` binary as a user runs it.

use std::process::Command;

fn seamap(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_seamap"))
        .args(args)
        .output()
        .expect("seamap runs")
}

#[test]
fn demo_fuses_the_built_in_pass_and_writes_keyframes() {
    let dir = std::env::temp_dir().join(format!("seamap-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let kfc = dir.join("demo.kfc");
    let out = seamap(&["demo", "--seconds", "2", "--kfc", kfc.to_str().unwrap()]);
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
    let out = seamap(&["demo", "--rig", rig.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("camera.fy"), "{stderr}");
    let out = seamap(&["demo", "--params", "lake"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("preset"));
    std::fs::remove_dir_all(&dir).unwrap();
}
