//! Authentication and authorisation against the real server: tokens made by
//! `seamap-server token create`, kept in a tokens file; every gRPC service and the HTTP
//! API refuse a caller without a known token (UNAUTHENTICATED / 401) or without the scope
//! the call needs (PERMISSION_DENIED / 403, the scope named), and serve the right one.
//! The ingest stream refuses items for a session its token may not stream into, in band.
//! A server without tokens stays on loopback unless told `--insecure`.

use std::path::Path;
use std::process::Command;

use seamap_client::SeamapClient;
use seamap_client::http::request_with;
use seamap_proto::v1;
use seamap_tests::{ServerProcess, create_token, pose_messages, python, workspace_binary};
use tonic::Code;

fn code(error: &anyhow::Error) -> Code {
    error
        .downcast_ref::<tonic::Status>()
        .unwrap_or_else(|| panic!("not a gRPC status: {error:#}"))
        .code()
}

fn message(error: &anyhow::Error) -> String {
    error
        .downcast_ref::<tonic::Status>()
        .map_or_else(|| format!("{error:#}"), |s| s.message().to_owned())
}

/// The response head of a GET on `path`, lower-cased after the status line (a stream's
/// body never ends, so only the head is read).
fn push_channel_head(http: std::net::SocketAddr, path: &str) -> String {
    use std::io::{Read, Write};
    let mut stream = std::net::TcpStream::connect(http).unwrap();
    write!(stream, "GET {path} HTTP/1.1\r\nHost: {http}\r\n\r\n").unwrap();
    let mut head = Vec::new();
    let mut byte = [0u8];
    while !head.ends_with(b"\r\n\r\n") && stream.read(&mut byte).unwrap() == 1 {
        head.push(byte[0]);
    }
    let head = String::from_utf8(head).unwrap();
    let (status, rest) = head.split_once("\r\n").unwrap_or((&head, ""));
    format!("{status}\r\n{}", rest.to_ascii_lowercase())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_transport_refuses_callers_without_the_scope_they_need() {
    let (ops, ops_entry) = create_token("ops", &["admin"]);
    let (pilot, pilot_entry) = create_token("rov1", &["ingest:dive-*"]);
    let (planner, planner_entry) = create_token("planner", &["read:dive-*"]);
    let (stranger, stranger_entry) = create_token("rov9", &["ingest:tank"]);
    let tokens = std::env::temp_dir().join(format!("seamap-auth-{}.toml", std::process::id()));
    std::fs::write(
        &tokens,
        [ops_entry, pilot_entry, planner_entry, stranger_entry].join("\n"),
    )
    .unwrap();
    let server = ServerProcess::start(&["--auth-tokens-file", tokens.to_str().unwrap(), "--no-zenoh"]);
    let url = server.grpc_url();
    let connect = |token: Option<&str>| {
        let url = url.clone();
        let token = token.map(str::to_owned);
        async move {
            let client = SeamapClient::connect(&url).await.unwrap();
            match token {
                Some(t) => client.with_token(&t).unwrap(),
                None => client,
            }
        }
    };

    // No token, or one the server does not know: UNAUTHENTICATED.
    let mut anonymous = connect(None).await;
    let e = anonymous.list_sessions().await.unwrap_err();
    assert_eq!(code(&e), Code::Unauthenticated, "{e:#}");
    assert!(message(&e).contains("authorization: Bearer"), "{e:#}");
    let mut forged = connect(Some(&format!("smk_{}", "0".repeat(64)))).await;
    let e = forged
        .create_session("x", v1::SessionSpec::default())
        .await
        .unwrap_err();
    assert_eq!(code(&e), Code::Unauthenticated, "{e:#}");

    // The admin makes two sessions with a vehicle each.
    let mut admin = connect(Some(&ops)).await;
    let rig = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/rigs/tank.toml"))
        .unwrap();
    for session in ["dive-1", "tank"] {
        admin
            .create_session(session, v1::SessionSpec::default())
            .await
            .unwrap();
        admin
            .register(v1::RegisterVehicleRequest {
                session_id: session.into(),
                vehicle_id: "rov1".into(),
                rig_toml: rig.clone(),
                ..Default::default()
            })
            .await
            .unwrap();
    }

    // A read token reads what it may, and nothing else.
    let mut reader = connect(Some(&planner)).await;
    let listed: Vec<_> = reader
        .list_sessions()
        .await
        .unwrap()
        .into_iter()
        .map(|s| s.session_id)
        .collect();
    assert_eq!(listed, ["dive-1"]);
    reader
        .occupancy_at("dive-1", &[seamap_core::geometry::Point::new(1.0, 0.0, 0.0)])
        .await
        .unwrap();
    let e = reader
        .occupancy_at("tank", &[seamap_core::geometry::Point::new(1.0, 0.0, 0.0)])
        .await
        .unwrap_err();
    assert_eq!(code(&e), Code::PermissionDenied, "{e:#}");
    assert!(
        message(&e).contains("token \"planner\" lacks the scope this needs: read:tank"),
        "{e:#}"
    );
    let reset = || v1::MapEdit {
        edit: Some(v1::map_edit::Edit::Reset(v1::ResetMap {})),
    };
    let e = reader.edit_map("dive-1", reset()).await.unwrap_err();
    assert_eq!(code(&e), Code::PermissionDenied, "{e:#}");
    assert!(message(&e).contains("ingest:dive-1"), "{e:#}");
    let mut sender = connect(Some(&pilot)).await;
    let edited = sender.edit_map("dive-1", reset()).await.unwrap();
    assert_eq!(
        (edited.map_version, edited.forgotten),
        (1, 0),
        "one version step on an empty map"
    );
    let e = sender
        .edit_map("dive-1", v1::MapEdit::default())
        .await
        .unwrap_err();
    assert_eq!(code(&e), Code::InvalidArgument, "{e:#}");
    assert!(message(&e).contains("`edit` must be set"), "{e:#}");
    let shift = || v1::NavigationCorrection {
        vehicle_id: "nobody".into(),
        correction: Some(v1::navigation_correction::Correction::Alignment(
            v1::OdomAlignment {
                from_s: None,
                t_map_odom: Some(v1::Transform::default()),
            },
        )),
    };
    let e = reader.correct_navigation("dive-1", shift()).await.unwrap_err();
    assert_eq!(code(&e), Code::PermissionDenied, "{e:#}");
    assert!(message(&e).contains("ingest:dive-1"), "{e:#}");
    let e = sender.correct_navigation("dive-1", shift()).await.unwrap_err();
    assert_eq!(code(&e), Code::NotFound, "{e:#}");
    assert!(message(&e).contains("no vehicle \"nobody\""), "{e:#}");
    for e in [
        reader
            .create_session("mine", v1::SessionSpec::default())
            .await
            .unwrap_err(),
        reader.delete_session("dive-1").await.unwrap_err(),
        reader.close_session("dive-1").await.unwrap_err(),
    ] {
        assert_eq!(code(&e), Code::PermissionDenied, "{e:#}");
        assert!(message(&e).contains("needs: admin"), "{e:#}");
    }
    assert_eq!(
        admin.list_sessions().await.unwrap().len(),
        2,
        "nothing was deleted"
    );

    // Ingest: refused in band, naming the scope, unless the token may stream there.
    let denied = |report: &seamap_client::ingest::StreamReport, session: &str| {
        assert_eq!(report.last.accepted, 0, "{report:?}");
        assert_eq!(report.rejections.len(), 5, "{report:?}");
        for r in &report.rejections {
            assert_eq!(r.reason, v1::RejectReason::PermissionDenied as i32, "{r:?}");
            assert!(r.message.contains(&format!("ingest:{session}")), "{r:?}");
        }
    };
    let send = |token: &str, session: &'static str| {
        let client = connect(Some(token));
        async move {
            client
                .await
                .stream(
                    session,
                    pose_messages("rov1", 5),
                    seamap_client::ingest::Pace::AsFastAsPossible,
                    |_| {},
                )
                .await
                .unwrap()
        }
    };
    denied(&send(&planner, "dive-1").await, "dive-1");
    denied(&send(&stranger, "dive-1").await, "dive-1");
    denied(&send(&pilot, "tank").await, "tank");
    let report = send(&pilot, "dive-1").await;
    assert_eq!(
        (report.last.accepted, report.rejections.len()),
        (5, 0),
        "{report:?}"
    );
    let e = anonymous
        .stream(
            "dive-1",
            pose_messages("rov1", 1),
            seamap_client::ingest::Pace::AsFastAsPossible,
            |_| {},
        )
        .await
        .unwrap_err();
    assert_eq!(code(&e), Code::Unauthenticated, "{e:#}");

    // HTTP: the same answers as 401 and 403, in the API's JSON error shape.
    let http = |method: &str, path: &str, token: Option<&str>, body: &str| {
        let bearer = token.map(|t| format!("Bearer {t}"));
        let mut headers = vec![("Content-Type", "application/json")];
        if let Some(b) = &bearer {
            headers.push(("Authorization", b.as_str()));
        }
        let (status, body) = request_with(server.http, method, path, &headers, body).unwrap();
        let text = String::from_utf8_lossy(&body).into_owned();
        (status, text)
    };
    let (status, body) = http("GET", "/v1/sessions", None, "");
    assert_eq!(status, 401, "{body}");
    assert!(body.starts_with("{\"error\":"), "{body}");
    let (status, body) = http("GET", "/v1/sessions", Some(&planner), "");
    assert!(
        status == 200
            && body.contains(r#""session_id":"dive-1""#)
            && !body.contains(r#""session_id":"tank""#),
        "{body}"
    );
    let (status, body) = http("DELETE", "/v1/sessions/dive-1", Some(&planner), "");
    assert!(status == 403 && body.contains("needs: admin"), "{status} {body}");
    let points = r#"{"points": [[1.0, 0.0, 0.0]]}"#;
    let (status, body) = http("POST", "/v1/sessions/tank/occupancy", Some(&planner), points);
    assert!(status == 403 && body.contains("read:tank"), "{status} {body}");
    let (status, body) = http("POST", "/v1/sessions/dive-1/occupancy", Some(&planner), points);
    assert_eq!(status, 200, "{body}");
    // Editing a map is writing into it: a reader may not, a sender to the session may.
    let (status, body) = http("POST", "/v1/sessions/dive-1/reset", Some(&planner), "{}");
    assert!(status == 403 && body.contains("ingest:dive-1"), "{status} {body}");
    let (status, body) = http("POST", "/v1/sessions/dive-1/reset", Some(&pilot), "{}");
    assert!(
        status == 200 && body.contains(r#""forgotten":0"#),
        "{status} {body}"
    );
    let inverted = r#"{"min": [1, 0, 0], "max": [0, 1, 1]}"#;
    let (status, body) = http("POST", "/v1/sessions/dive-1/clear_box", Some(&pilot), inverted);
    assert!(
        status == 400 && body.contains("must not exceed max"),
        "{status} {body}"
    );
    let (status, body) = http("POST", "/v1/sessions/tank/close", Some(&stranger), "");
    assert!(status == 403 && body.contains("needs: admin"), "{status} {body}");
    let (status, body) = http("POST", "/v1/sessions/tank/close", Some(&ops), "");
    assert_eq!(status, 200, "{body}");
    // The push channel takes the token as a header or, for a browser's EventSource that
    // sends none, as `?access_token=`.
    let watch = |session: &str, token: Option<&str>| {
        let query = token.map_or(String::new(), |t| format!("?access_token={t}"));
        push_channel_head(server.http, &format!("/v1/sessions/{session}/watch{query}"))
    };
    assert!(watch("dive-1", None).starts_with("HTTP/1.1 401"));
    assert!(watch("dive-1", Some("smk_unknown")).starts_with("HTTP/1.1 401"));
    assert!(watch("tank", Some(&planner)).starts_with("HTTP/1.1 403"));
    let head = watch("dive-1", Some(&planner));
    assert!(
        head.starts_with("HTTP/1.1 200") && head.contains("content-type: text/event-stream"),
        "{head}"
    );
    // Health, readiness and (by default) metrics need no token.
    for path in ["/healthz", "/readyz", "/metrics"] {
        assert_eq!(http("GET", path, None, "").0, 200, "{path}");
    }

    // A client in another language, with and without its token.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/grpc_client.py");
    let address = format!("127.0.0.1:{}", server.grpc.port());
    let run_python = |token: Option<&str>| {
        let mut command = Command::new(python());
        command.arg(&script).args([&address, "dive-1", "1,0,0"]);
        match token {
            Some(t) => command.env("SEAMAP_TOKEN", t),
            None => command.env_remove("SEAMAP_TOKEN"),
        };
        let out = command.output().expect("python runs");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    assert_eq!(run_python(None)["code"], "UNAUTHENTICATED");
    let answered = run_python(Some(&planner));
    assert_eq!(answered["sessions"], serde_json::json!(["dive-1"]), "{answered}");
    std::fs::remove_file(&tokens).unwrap();
}

#[test]
fn without_tokens_the_server_stays_on_loopback_unless_told_insecure() {
    let out = Command::new(workspace_binary("seamap-server"))
        .args([
            "--ephemeral",
            "--grpc-listen",
            "0.0.0.0:0",
            "--http-listen",
            "127.0.0.1:0",
        ])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{said}");
    assert!(
        said.contains("grpc.listen is 0.0.0.0:0 with authentication off") && said.contains("--insecure"),
        "{said}"
    );
    let out = Command::new(workspace_binary("seamap-server"))
        .args(["--ephemeral", "--zenoh-listen", "tcp/0.0.0.0:0", "--check-config"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && said.contains("zenoh.listen"), "{said}");
    // Told so, it serves on every interface, and says what that means.
    let mut child = Command::new(workspace_binary("seamap-server"))
        .args([
            "--ephemeral",
            "--insecure",
            "--no-zenoh",
            "--no-http",
            "--log",
            "warn",
        ])
        .args(["--grpc-listen", "0.0.0.0:0"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    assert!(line.starts_with("grpc listening on 0.0.0.0:"), "{line:?}");
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(said.contains("authentication is off"), "{said}");
}
