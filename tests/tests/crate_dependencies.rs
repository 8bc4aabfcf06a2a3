//! The crates' dependency rules (ARCHITECTURE.md), checked on the real dependency trees:
//! the core, the simulator and the segmentation crate build without the network stack,
//! and the client does not depend on the server.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// Crates that bring the network, the ONNX Runtime or the wire schema.
const SERVICE_STACK: [&str; 7] = ["tokio", "tonic", "axum", "hyper", "zenoh", "ort", "prost"];

/// Every package in `package`'s dependency tree (normal, build and dev edges), by name.
fn dependency_names(package: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(cargo)
        .current_dir(workspace)
        .args([
            "tree",
            "--locked",
            "--offline",
            "--prefix",
            "none",
            "--format",
            "{p}",
            "-p",
        ])
        .arg(package)
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .expect("cargo tree prints UTF-8")
        .lines()
        .filter_map(|line| line.split_whitespace().next())
        .map(str::to_owned)
        .collect()
}

fn service_stack_in(package: &str) -> Vec<String> {
    let names = dependency_names(package);
    SERVICE_STACK
        .iter()
        .filter(|name| names.contains(**name))
        .map(|name| name.to_string())
        .collect()
}

#[test]
fn the_core_and_the_simulator_build_without_the_network() {
    // seamap-ros2 speaks rmw_zenoh's keys and CDR, but leaves the network to its callers.
    for package in ["seamap-core", "seamap-sim", "seamap-ros2"] {
        let found = service_stack_in(package);
        assert!(found.is_empty(), "{package} depends on {found:?}");
    }
    // The segmentation crate brings ONNX Runtime and nothing of the service.
    let found = service_stack_in("seamap-segmentation");
    assert_eq!(found, ["ort"], "seamap-segmentation depends on {found:?}");
}

#[test]
fn the_client_does_not_depend_on_the_server() {
    let names = dependency_names("seamap-client");
    assert!(names.contains("seamap-proto") && names.contains("seamap-core"));
    assert!(
        !names.contains("seamap-server"),
        "seamap-client depends on seamap-server"
    );
}

#[test]
fn the_check_sees_the_stack_where_it_is() {
    // The same check on the server finds every part of the stack it uses: the tree is read.
    let found = service_stack_in("seamap-server");
    for name in ["tokio", "tonic", "axum", "hyper", "zenoh", "ort", "prost"] {
        assert!(found.iter().any(|f| f == name), "{name} missing from {found:?}");
    }
}
