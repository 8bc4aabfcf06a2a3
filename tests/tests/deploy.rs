//! The deployment files cannot be run here, so they are checked against the binary: every
//! config file passes `seamap-server --check-config`, every flag and `SEAMAP_*`
//! variable they use is one `seamap-server --help` documents, and each keeps the data
//! directory its configuration names on storage that outlives the process.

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

/// Where the deployments' configurations read their API tokens.
const TOKENS_FILE: &str = "/etc/seamap/secrets/tokens.toml";

/// Where they read their TLS certificate and key.
const TLS_CERT: &str = "/etc/seamap/tls/tls.crt";
const TLS_KEY: &str = "/etc/seamap/tls/tls.key";

/// Where a standalone deployment reads Zenoh's users (zenoh.auth.users_file).
const ZENOH_USERS: &str = "/etc/seamap/secrets/zenoh-users";

/// A path of its own for a file one call writes: tests run in threads of one process, and
/// one rewriting a file (truncating it first) while another's server reads it would race.
fn own_path(stem: &str, extension: &str) -> PathBuf {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    std::env::temp_dir().join(format!(
        "seamap-deploy-{stem}-{}-{n}.{extension}",
        std::process::id()
    ))
}

/// A tokens file as `seamap-server token create` makes its entries.
fn tokens_file() -> PathBuf {
    let out = Command::new(workspace_binary("seamap-server"))
        .args(["token", "create", "--name", "ops", "--scope", "admin"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let entry = &text[text.find("[[auth.tokens]]").unwrap()..];
    let path = own_path("tokens", "toml");
    std::fs::write(&path, entry.replace("[[auth.tokens]]", "[[tokens]]")).unwrap();
    path
}

/// What a deployment mounts from its secrets, made here: `--auth-tokens-file`,
/// `--tls-cert` and `--tls-key` with a tokens file, a certificate and its key.
fn secrets() -> Vec<String> {
    let tokens = tokens_file();
    let cert = rcgen::generate_simple_self_signed(vec!["localhost".into()]).unwrap();
    let (crt, key) = (own_path("tls", "crt"), own_path("tls", "key"));
    std::fs::write(&crt, cert.cert.pem()).unwrap();
    std::fs::write(&key, cert.signing_key.serialize_pem()).unwrap();
    [
        ("--auth-tokens-file", tokens),
        ("--tls-cert", crt),
        ("--tls-key", key),
    ]
    .into_iter()
    .flat_map(|(flag, path)| [flag.to_owned(), path.to_str().unwrap().to_owned()])
    .collect()
}

/// Whether a configuration has Zenoh's users log in (a standalone server's does).
fn zenoh_logs_in(config: &Path) -> bool {
    std::fs::read_to_string(config).unwrap().contains("[zenoh.auth]")
}

/// `seamap-server --config CONFIG` with the deployment's secrets (Zenoh's users file too
/// where the configuration asks for one), then `last`.
fn with_secrets(config: &Path, last: &str) -> (bool, String) {
    let mut secrets = secrets();
    if zenoh_logs_in(config) {
        let users = own_path("zenoh-users", "txt");
        std::fs::write(&users, "rov1:a-long-password\n").unwrap();
        secrets.extend([
            "--zenoh-users-file".to_owned(),
            users.to_str().unwrap().to_owned(),
        ]);
    }
    let mut args = vec!["--config", config.to_str().unwrap()];
    args.extend(secrets.iter().map(String::as_str));
    args.push(last);
    server(&args)
}

/// The file passes `--check-config` with its tokens file and certificate in place, and
/// is refused without them: a deployment never serves its non-loopback ports
/// unauthenticated or in plaintext.
fn check_config(path: &Path) {
    let (ok, text) = with_secrets(path, "--check-config");
    assert!(ok, "{}: {text}", path.display());
    let config = path.to_str().unwrap();
    let (ok, text) = server(&["--config", config, "--check-config"]);
    assert!(
        !ok && text.contains(&format!("auth.tokens_file {TOKENS_FILE}")),
        "{}: {text}",
        path.display()
    );
    let tokens = tokens_file();
    let (ok, text) = server(&[
        "--config",
        config,
        "--auth-tokens-file",
        tokens.to_str().unwrap(),
        "--check-config",
    ]);
    assert!(!ok && text.contains(TLS_CERT), "{}: {text}", path.display());
    if zenoh_logs_in(path) {
        let mut args = vec!["--config", config];
        let secrets = secrets();
        args.extend(secrets.iter().map(String::as_str));
        args.push("--check-config");
        let (ok, text) = server(&args);
        assert!(!ok && text.contains(ZENOH_USERS), "{}: {text}", path.display());
    }
    let (ok, text) = with_secrets(path, "--print-config");
    assert!(ok, "{text}");
    assert!(
        text.contains("listen = \"0.0.0.0:50051\""),
        "{}: {text}",
        path.display()
    );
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
    let (ok, text) = with_secrets(&bad, "--check-config");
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

/// The data directory a config file resolves to (`--print-config`).
fn data_dir_of(config: &Path) -> String {
    let (ok, text) = with_secrets(config, "--print-config");
    assert!(ok, "{text}");
    let line = text
        .lines()
        .find(|l| l.starts_with("data_dir = "))
        .unwrap_or_else(|| panic!("no data_dir in {text}"));
    line.trim_start_matches("data_dir = ")
        .trim_matches('"')
        .to_owned()
}

#[test]
fn every_deployment_keeps_the_data_directory_on_persistent_storage() {
    let read = |file: &str| std::fs::read_to_string(deploy().join(file)).unwrap();
    let data_dir = data_dir_of(&deploy().join("config/seamap.toml"));
    assert_eq!(data_dir, data_dir_of(&deploy().join("config/seamap-routed.toml")));
    assert!(
        data_dir.starts_with('/'),
        "an absolute data directory: {data_dir}"
    );
    let k8s_config = read("k8s/configmap.yaml");
    assert!(
        k8s_config.contains(&format!("data_dir = \"{data_dir}\"")),
        "the ConfigMap's data_dir"
    );

    // The image declares it a volume; compose mounts a named volume there and waits
    // longer than the grace period.
    assert!(read("Dockerfile").contains(&format!("VOLUME {data_dir}")));
    let compose = read("compose.yaml");
    let mount = compose
        .lines()
        .find(|l| l.trim_end().ends_with(&format!(":{data_dir}")))
        .expect("compose mounts a volume at the data directory");
    let volume = mount.trim().trim_start_matches("- ").split(':').next().unwrap();
    assert!(
        compose.contains(&format!("\n  {volume}:")),
        "the named volume {volume} is declared"
    );
    assert!(compose.contains("stop_grace_period: 30s"));

    // Kubernetes: a claim, mounted at the data directory, one pod at a time, and a grace
    // period longer than the server's.
    let pvc = read("k8s/pvc.yaml");
    assert!(pvc.contains("kind: PersistentVolumeClaim") && pvc.contains("name: seamap-data"));
    let deployment = read("k8s/deployment.yaml");
    assert!(deployment.contains("claimName: seamap-data"));
    assert!(deployment.contains(&format!("mountPath: {data_dir}")));
    assert!(deployment.contains("type: Recreate"));
    assert!(deployment.contains("terminationGracePeriodSeconds: 30"));

    // systemd: the data directory is the unit's state directory.
    let unit = read("systemd/seamap-server.service");
    let state = unit
        .lines()
        .find_map(|l| l.strip_prefix("StateDirectory="))
        .expect("StateDirectory=");
    assert_eq!(format!("/var/lib/{state}"), data_dir);
    assert!(unit.contains(&format!("--data-dir {data_dir}")));
    assert!(unit.contains("TimeoutStopSec=30"));
}

#[test]
fn every_deployment_mounts_its_tokens_and_certificate_where_its_configuration_reads_them() {
    let read = |file: &str| std::fs::read_to_string(deploy().join(file)).unwrap();
    let line = format!("tokens_file = \"{TOKENS_FILE}\"");
    for file in [
        "config/seamap.toml",
        "config/seamap-routed.toml",
        "k8s/configmap.yaml",
    ] {
        assert!(read(file).contains(&line), "{file} reads {TOKENS_FILE}");
    }
    let dir = Path::new(TOKENS_FILE).parent().unwrap().to_str().unwrap();
    let deployment = read("k8s/deployment.yaml");
    assert!(
        deployment.contains(&format!("mountPath: {dir}")) && deployment.contains("secretName: seamap-tokens")
    );
    assert!(read("compose.yaml").contains(&format!(":{TOKENS_FILE}:ro")));
    let unit = read("systemd/seamap-server.service");
    assert!(unit.contains(&format!("LoadCredential=tokens.toml:{TOKENS_FILE}")));
    assert!(unit.contains("--auth-tokens-file ${CREDENTIALS_DIRECTORY}/tokens.toml"));
    // Zenoh's users: the standalone server's peers log in.
    assert!(read("config/seamap.toml").contains(&format!("users_file = \"{ZENOH_USERS}\"")));
    assert!(unit.contains(&format!("LoadCredential=zenoh-users:{ZENOH_USERS}")));
    assert!(unit.contains("--zenoh-users-file ${CREDENTIALS_DIRECTORY}/zenoh-users"));
    // TLS: the same files, from a kubernetes.io/tls Secret, bind mounts, credentials;
    // the probes speak HTTPS.
    for file in [
        "config/seamap.toml",
        "config/seamap-routed.toml",
        "k8s/configmap.yaml",
    ] {
        let text = read(file);
        assert!(
            text.contains(&format!("cert_file = \"{TLS_CERT}\""))
                && text.contains(&format!("key_file = \"{TLS_KEY}\"")),
            "{file} serves TLS"
        );
    }
    assert!(
        deployment.contains("mountPath: /etc/seamap/tls") && deployment.contains("secretName: seamap-tls")
    );
    assert_eq!(
        deployment.matches("scheme: HTTPS").count(),
        2,
        "both probes over HTTPS"
    );
    let compose = read("compose.yaml");
    assert!(compose.contains(&format!(":{TLS_CERT}:ro")) && compose.contains(&format!(":{TLS_KEY}:ro")));
    assert!(unit.contains(&format!("LoadCredential=tls.crt:{TLS_CERT}")));
    assert!(
        unit.contains(
            "--tls-cert ${CREDENTIALS_DIRECTORY}/tls.crt --tls-key ${CREDENTIALS_DIRECTORY}/tls.key"
        )
    );
}
