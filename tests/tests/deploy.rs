//! The deployment files cannot be run here, so they are checked against the binary: every
//! config file passes `seamap-server --check-config`, and every flag and `SEAMAP_*`
//! variable they use is one `seamap-server --help` documents.

use std::path::{Path, PathBuf};
use std::process::Command;

use seamap_tests::workspace_binary;

fn deploy() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy")
}

fn server(args: &[&str]) -> (bool, String) {
    let out = Command::new(workspace_binary("seamap-server"))
        .args(args)
        .output()
        .expect("seamap-server runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

fn check_config(path: &Path) {
    let (ok, text) = server(&["--config", path.to_str().unwrap(), "--check-config"]);
    assert!(ok, "{}: {text}", path.display());
}

/// The words starting with `prefix` in a text (flags `--x-y`, variables `SEAMAP_X`).
fn words(text: &str, prefix: &str) -> Vec<String> {
    text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-' || c == '_'))
        .filter(|w| w.starts_with(prefix) && w.len() > prefix.len())
        .map(str::to_owned)
        .collect()
}

#[test]
fn every_config_file_is_valid() {
    for entry in std::fs::read_dir(deploy().join("config")).unwrap() {
        check_config(&entry.unwrap().path());
    }
    // The ConfigMap carries a config file of its own.
    let configmap = std::fs::read_to_string(deploy().join("k8s/configmap.yaml")).unwrap();
    let (_, body) = configmap
        .split_once("seamap.toml: |\n")
        .expect("the ConfigMap has seamap.toml");
    let toml: String = body
        .lines()
        .map(|l| l.strip_prefix("    ").unwrap_or(l))
        .collect::<Vec<_>>()
        .join("\n");
    let path = std::env::temp_dir().join(format!("seamap-configmap-{}.toml", std::process::id()));
    std::fs::write(&path, toml).unwrap();
    check_config(&path);
    std::fs::remove_file(&path).unwrap();
    // A wrong key is refused with its name.
    let bad = std::env::temp_dir().join(format!("seamap-bad-{}.toml", std::process::id()));
    std::fs::write(
        &bad,
        "[grpc]\nenabled = true\nlisten = \"0.0.0.0:50051\"\nport = 1\n",
    )
    .unwrap();
    let (ok, text) = server(&["--config", bad.to_str().unwrap(), "--check-config"]);
    assert!(!ok && text.contains("port"), "{text}");
    std::fs::remove_file(&bad).unwrap();
}

#[test]
fn help_documents_every_configuration_key() {
    let (ok, help) = server(&["--help"]);
    assert!(ok);
    let (ok, config) = server(&["--print-config"]);
    assert!(ok);
    let mut section = String::new();
    let mut keys = 0;
    for line in config.lines() {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = format!("{name}.");
        } else if let Some((key, _)) = line.split_once(" = ") {
            let key = format!("{section}{key}");
            assert!(
                help.lines()
                    .any(|l| l.trim_start().starts_with(&format!("{key} "))),
                "`seamap-server --help` does not document {key}"
            );
            keys += 1;
        }
    }
    assert!(keys >= 15, "{config}");
}

#[test]
fn the_deployment_files_use_only_documented_flags_and_variables() {
    let (ok, help) = server(&["--help"]);
    assert!(ok);
    let files = [
        "Dockerfile",
        "compose.yaml",
        "k8s/deployment.yaml",
        "systemd/seamap-server.service",
    ];
    let mut checked = 0;
    for file in files {
        let text = std::fs::read_to_string(deploy().join(file)).unwrap();
        // The lines that start the server or set its environment.
        let invocations: String = text
            .lines()
            .filter(|l| {
                [
                    "ENTRYPOINT",
                    "HEALTHCHECK",
                    "command:",
                    "args:",
                    "ExecStart=",
                    "SEAMAP_",
                ]
                .iter()
                .any(|k| l.contains(k))
            })
            .collect::<Vec<_>>()
            .join("\n");
        let used: Vec<String> = words(&invocations, "--")
            .into_iter()
            .chain(words(&invocations, "SEAMAP_"))
            .collect();
        for word in used {
            assert!(
                help.split(|c: char| c.is_whitespace() || c == '=' || c == '[' || c == ']' || c == ',')
                    .any(|w| w == word),
                "{file} uses {word}, which `seamap-server --help` does not document"
            );
            checked += 1;
        }
    }
    assert!(checked >= 8, "only {checked} flags and variables found");
}

#[test]
fn a_startup_error_is_one_line_even_with_backtraces_asked_for() {
    let out = Command::new(workspace_binary("seamap-server"))
        .args(["--config", "/nonexistent/seamap.toml", "--check-config"])
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("seamap-server runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.starts_with("error: ") && stderr.contains("/nonexistent/seamap.toml"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}
