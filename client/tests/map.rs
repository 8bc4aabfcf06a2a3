//! `seamap map` as a user runs it: a KFC1 file in, one summary line and an export out.

use std::process::Command;

fn seamap(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_seamap"))
        .args(args)
        .output()
        .expect("seamap runs")
}

#[test]
fn maps_a_kfc_file_with_every_backend_and_exports() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("map-cli");
    std::fs::create_dir_all(&dir).unwrap();
    let kfc = dir.join("pass.kfc");
    assert!(
        seamap(&["demo", "--seconds", "1.5", "--kfc", kfc.to_str().unwrap()])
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
}
