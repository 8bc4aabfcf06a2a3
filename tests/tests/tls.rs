//! TLS on the real server: a certificate authority and a server certificate made here
//! (`rcgen`); seamap's client, the Python gRPC client and `grpcurl -cacert` connect over
//! TLS, HTTPS answers, a plaintext client gets nothing, and SIGHUP swaps in a renewed
//! certificate without a restart.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use rcgen::{CertificateParams, CertifiedIssuer, DnType, KeyPair};
use seamap_client::SeamapClient;
use seamap_proto::v1;
use seamap_tests::certificates::{certificate_authority, certificates, write, write_certificates};
use seamap_tests::{ServerProcess, python, wait_until, workspace_binary};

/// The certificate the server presents on `port` (PEM), read by Python's `ssl` with `ca`.
fn served_certificate(port: u16, ca: &Path) -> String {
    let code = "import ssl, sys; print(ssl.get_server_certificate(('localhost', int(sys.argv[1])), ca_certs=sys.argv[2]))";
    let out = Command::new(python())
        .args(["-c", code, &port.to_string(), ca.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// The cipher suite a TLS 1.3 handshake with the server on `port` settles on, Python's
/// `ssl` (OpenSSL) offering its default order (AES-256-GCM first).
fn negotiated_cipher(port: u16, ca: &Path) -> String {
    let code = "import socket, ssl, sys\n\
        context = ssl.create_default_context(cafile=sys.argv[2])\n\
        with socket.create_connection(('localhost', int(sys.argv[1]))) as raw:\n\
        \x20   with context.wrap_socket(raw, server_hostname='localhost') as tls:\n\
        \x20       print(tls.version(), tls.cipher()[0])";
    let out = Command::new(python())
        .args(["-c", code, &port.to_string(), ca.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().trim().to_owned()
}

fn normalised(pem: &str) -> String {
    pem.split_whitespace().collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_connect_over_tls_plaintext_is_refused_and_sighup_renews_the_certificate() {
    let dir = std::env::temp_dir().join(format!("seamap-tls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pems = certificates("seamap first");
    let (ca, cert, key) = write_certificates(&dir, &pems);
    let (ca_pem, cert_pem, _) = pems;
    // Its log says when a SIGHUP has been handled.
    let log = dir.join("server.log");
    let log_file = std::fs::File::create(&log).unwrap();
    let server = ServerProcess::start_with(
        &[
            "--no-zenoh",
            "--tls-cert",
            cert.to_str().unwrap(),
            "--tls-key",
            key.to_str().unwrap(),
        ],
        |command| {
            command.stderr(log_file);
        },
    );
    let url = format!("https://localhost:{}", server.grpc.port());

    // seamap's own client, through the library and the CLI.
    let mut client = SeamapClient::connect_tls(&url, ca_pem.as_bytes()).await.unwrap();
    client
        .create_session("s", v1::SessionSpec::default())
        .await
        .unwrap();
    let out = Command::new(workspace_binary("seamap"))
        .args([
            "--server",
            &url,
            "--ca",
            ca.to_str().unwrap(),
            "session",
            "show",
            "s",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("s  open"));

    // A plaintext client gets no answer; one that does not trust the CA neither.
    let plain = SeamapClient::connect(&format!("http://127.0.0.1:{}", server.grpc.port())).await;
    if let Ok(mut plain) = plain {
        assert!(plain.list_sessions().await.is_err(), "plaintext was served");
    }
    let (other_ca, _, _) = certificates("other");
    let stranger = SeamapClient::connect_tls(&url, other_ca.as_bytes()).await;
    assert!(stranger.is_err(), "a certificate from another CA was accepted");

    // Python's gRPC over TLS, and grpcurl with -cacert.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/grpc_client.py");
    let out = Command::new(python())
        .arg(&script)
        .args([&format!("localhost:{}", server.grpc.port()), "s", "1,0,0"])
        .env("SEAMAP_CA", &ca)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let answer: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(answer["sessions"], serde_json::json!(["s"]), "{answer}");
    let grpcurl = python().with_file_name("grpcurl");
    let out = Command::new(&grpcurl)
        .args([
            "-cacert",
            ca.to_str().unwrap(),
            &format!("localhost:{}", server.grpc.port()),
            "list",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("seamap.v1.Sessions"));
    let out = Command::new(&grpcurl)
        .args(["-plaintext", &format!("127.0.0.1:{}", server.grpc.port()), "list"])
        .output()
        .unwrap();
    assert!(!out.status.success(), "grpcurl -plaintext was answered");

    // HTTPS: the JSON API over TLS; plain HTTP is not answered.
    let code = "import ssl, sys, urllib.request; c = ssl.create_default_context(cafile=sys.argv[2]); \
                print(urllib.request.urlopen(f'https://localhost:{sys.argv[1]}/v1/sessions/s', context=c).read().decode())";
    let out = Command::new(python())
        .args(["-c", code, &server.http.port().to_string(), ca.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains(r#""session_id":"s""#));
    assert!(
        seamap_client::http::request(server.http, "GET", "/healthz", "")
            .map_or(true, |(status, _)| status != 200)
    );

    // The server's order decides: AES-128-GCM, whatever the client lists first.
    assert_eq!(
        negotiated_cipher(server.http.port(), &ca),
        "TLSv1.3 TLS_AES_128_GCM_SHA256"
    );

    // A renewed certificate, then SIGHUP: new handshakes get it, the server stays up.
    assert_eq!(
        normalised(&served_certificate(server.http.port(), &ca)),
        normalised(&cert_pem)
    );
    let (ca2_pem, cert2_pem, key2_pem) = certificates("seamap renewed");
    write(&dir, "ca.pem", &format!("{ca_pem}{ca2_pem}"));
    write(&dir, "server.pem", &cert2_pem);
    write(&dir, "server.key", &key2_pem);
    let hup = Command::new("kill")
        .args(["-HUP", &server.pid().to_string()])
        .status()
        .unwrap();
    assert!(hup.success());
    wait_until("SIGHUP swapping the certificate", Duration::from_secs(10), || {
        std::future::ready(normalised(&served_certificate(server.grpc.port(), &ca)) == normalised(&cert2_pem))
    })
    .await;
    assert_eq!(
        normalised(&served_certificate(server.http.port(), &ca)),
        normalised(&cert2_pem)
    );
    // A broken pair is refused and the renewed one stays.
    write(&dir, "server.key", "not a key");
    Command::new("kill")
        .args(["-HUP", &server.pid().to_string()])
        .status()
        .unwrap();
    wait_until(
        "the server refusing the broken pair",
        Duration::from_secs(10),
        || {
            let said = std::fs::read_to_string(&log).unwrap_or_default();
            std::future::ready(said.contains("SIGHUP: keeping the old certificate"))
        },
    )
    .await;
    assert_eq!(
        normalised(&served_certificate(server.grpc.port(), &ca)),
        normalised(&cert2_pem)
    );
    let mut again = SeamapClient::connect_tls(&url, format!("{ca_pem}{ca2_pem}").as_bytes())
        .await
        .unwrap();
    assert_eq!(again.list_sessions().await.unwrap().len(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A client certificate with subject CN `common_name` signed by `issuer`: (cert PEM, key PEM).
fn client_certificate(issuer: &CertifiedIssuer<'_, KeyPair>, common_name: &str) -> (String, String) {
    let mut params = CertificateParams::new(Vec::new()).unwrap();
    params.distinguished_name.push(DnType::CommonName, common_name);
    params.extended_key_usages = vec![rcgen::ExtendedKeyUsagePurpose::ClientAuth];
    let key = KeyPair::generate().unwrap();
    let cert = params.signed_by(&key, issuer).unwrap();
    (cert.pem(), key.serialize_pem())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_certificates_name_callers_by_common_name_with_their_scopes() {
    let dir = std::env::temp_dir().join(format!("seamap-mtls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (ca, cert, key) = write_certificates(&dir, &certificates("seamap mtls server"));
    let clients = certificate_authority("seamap clients CA");
    let client_ca = write(&dir, "clients-ca.pem", &clients.pem());
    let pair = |name: &str, issuer: &CertifiedIssuer<'_, KeyPair>| {
        let (cert, key) = client_certificate(issuer, name);
        (
            write(&dir, &format!("{name}.pem"), &cert),
            write(&dir, &format!("{name}.key"), &key),
        )
    };
    let ops = pair("ops-1", &clients);
    let planner = pair("planner-1", &clients);
    let stranger = pair("stranger", &clients);
    let forged = pair("ops-1-forged", &certificate_authority("not trusted"));
    let config = write(
        &dir,
        "seamap.toml",
        r#"[[auth.clients]]
name = "ops"
common_name = "ops-1"
scopes = ["admin"]

[[auth.clients]]
name = "planner"
common_name = "planner-1"
scopes = ["read:*"]
"#,
    );
    let server = ServerProcess::start(&[
        "--config",
        config.to_str().unwrap(),
        "--no-zenoh",
        "--tls-cert",
        cert.to_str().unwrap(),
        "--tls-key",
        key.to_str().unwrap(),
        "--tls-client-ca",
        client_ca.to_str().unwrap(),
    ]);
    let target = format!("localhost:{}", server.grpc.port());
    let grpcurl = |client: Option<&(PathBuf, PathBuf)>, args: &[&str]| {
        let mut command = Command::new(python().with_file_name("grpcurl"));
        command.args(["-cacert", ca.to_str().unwrap()]);
        if let Some((cert, key)) = client {
            command.args(["-cert", cert.to_str().unwrap(), "-key", key.to_str().unwrap()]);
        }
        let out = command
            .arg("-d")
            .arg(args[0])
            .arg(&target)
            .args(&args[1..])
            .output()
            .unwrap();
        (
            out.status.success(),
            format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            ),
        )
    };
    let create = [r#"{"session_id": "s"}"#, "seamap.v1.Sessions/CreateSession"];
    // The admin certificate creates a session; the planner's may only read.
    let (ok, out) = grpcurl(Some(&ops), &create);
    assert!(ok, "{out}");
    let (ok, out) = grpcurl(
        Some(&planner),
        &[r#"{"session_id": "t"}"#, "seamap.v1.Sessions/CreateSession"],
    );
    assert!(
        !ok && out.contains("PermissionDenied")
            && out.contains("\"planner\" lacks the scope this needs: admin"),
        "{out}"
    );
    // No certificate and no token; a certificate the server does not list; one from an
    // untrusted CA (its handshake fails).
    let (ok, out) = grpcurl(None, &create);
    assert!(!ok && out.contains("Unauthenticated"), "{out}");
    let (ok, out) = grpcurl(Some(&stranger), &create);
    assert!(!ok && out.contains("not in auth.clients"), "{out}");
    let (ok, out) = grpcurl(Some(&forged), &create);
    assert!(!ok && !out.contains("AlreadyExists"), "{out}");

    // Python's gRPC presenting the planner's certificate reads.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/grpc_client.py");
    let out = Command::new(python())
        .arg(&script)
        .args([target.as_str(), "s", "1,0,0"])
        .env("SEAMAP_CA", &ca)
        .env("SEAMAP_CLIENT_CERT", &planner.0)
        .env("SEAMAP_CLIENT_KEY", &planner.1)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let answer: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(answer["sessions"], serde_json::json!(["s"]), "{answer}");

    // HTTPS: the certificate names the caller too; without one, 401.
    let code = "import ssl, sys, urllib.request, urllib.error\n\
                c = ssl.create_default_context(cafile=sys.argv[2])\n\
                if len(sys.argv) > 3: c.load_cert_chain(sys.argv[3], sys.argv[4])\n\
                try: print(urllib.request.urlopen(f'https://localhost:{sys.argv[1]}/v1/sessions/s', context=c).status)\n\
                except urllib.error.HTTPError as e: print(e.code)";
    let https = |client: Option<&(PathBuf, PathBuf)>| {
        let mut command = Command::new(python());
        command.args(["-c", code, &server.http.port().to_string(), ca.to_str().unwrap()]);
        if let Some((cert, key)) = client {
            command.args([cert, key]);
        }
        let out = command.output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap().trim().to_owned()
    };
    assert_eq!(https(Some(&planner)), "200");
    assert_eq!(https(None), "401");
    std::fs::remove_dir_all(&dir).unwrap();
}
