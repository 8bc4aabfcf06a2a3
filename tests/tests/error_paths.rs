//! Error paths against the real server, as a careless or hostile client would meet them:
//! an ingest request over the gRPC limit ends the stream with a status naming the limit
//! (never a silent OK); a 10 KB id comes back cut to 64 characters; HTTP bodies need
//! `Content-Type: application/json` (415), and 404, 405 and 413 answer in the API's JSON
//! error shape; a Zenoh put on a key with wildcards is taken by no session and answered
//! on no key.

use std::time::Duration;

use prost::Message;
use seamap_client::SeamapClient;
use seamap_client::http::request_with;
use seamap_proto::v1;
use seamap_tests::{ServerProcess, free_port, wait_for_subscriber, wait_until};
use tonic::Code;

fn status(error: &anyhow::Error) -> &tonic::Status {
    error
        .downcast_ref::<tonic::Status>()
        .unwrap_or_else(|| panic!("not a gRPC status: {error:#}"))
}

fn pose(vehicle: &str, stamp_s: f64) -> v1::SensorMessage {
    v1::SensorMessage {
        vehicle_id: vehicle.into(),
        payload: Some(v1::sensor_message::Payload::Pose(v1::Pose {
            stamp_s,
            qw: 1.0,
            ..Default::default()
        })),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grpc_errors_name_the_limit_and_cut_long_ids() {
    let server = ServerProcess::start(&["--no-zenoh", "--max-item-bytes", "65536"]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    client
        .create_session("s", v1::SessionSpec::default())
        .await
        .unwrap();

    // A 10 KB id is echoed cut, with an ellipsis, so that the status stays deliverable.
    let long = "x".repeat(10_000);
    for e in [
        client.get_session(&long).await.unwrap_err(),
        client
            .create_session(&long, v1::SessionSpec::default())
            .await
            .unwrap_err(),
    ] {
        let s = status(&e);
        assert!(
            matches!(s.code(), Code::NotFound | Code::InvalidArgument),
            "{s:?}"
        );
        assert!(s.message().contains(&format!("{}…", "x".repeat(64))), "{s:?}");
        assert!(s.message().len() < 200, "{} bytes: {s:?}", s.message().len());
    }

    // An ingest request the gRPC limit cannot take ends the stream with a status that
    // names the limit and its setting.
    let (requests, outbound) = tokio::sync::mpsc::channel(4);
    let mut ingest =
        v1::ingest_client::IngestClient::new(client.channel()).max_encoding_message_size(usize::MAX);
    let small = v1::IngestRequest {
        session_id: "s".into(),
        sequence: 1,
        message: Some(pose("rov1", 0.0)),
        stream_id: String::new(),
    };
    let huge = v1::IngestRequest {
        sequence: 2,
        stream_id: "y".repeat(70_000),
        ..small.clone()
    };
    requests.send(small).await.unwrap();
    requests.send(huge).await.unwrap();
    let mut responses = ingest
        .stream(tokio_stream::wrappers::ReceiverStream::new(outbound))
        .await
        .unwrap()
        .into_inner();
    let ended = loop {
        match responses.message().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("the stream ended with OK"),
            Err(status) => break status,
        }
    };
    drop(requests);
    assert_eq!(ended.code(), Code::ResourceExhausted, "{ended:?}");
    assert!(
        ended.message().contains("ingest.max_item_bytes") && ended.message().contains("65536"),
        "{ended:?}"
    );

    // An item naming a 10 KB session is refused in band, the id cut.
    let report = client
        .stream(
            &long,
            vec![pose("rov1", 0.0)],
            seamap_client::ingest::Pace::AsFastAsPossible,
            |_| {},
        )
        .await
        .unwrap();
    let refusal = &report.rejections[0];
    assert_eq!(refusal.reason, v1::RejectReason::UnknownSession as i32);
    assert!(refusal.message.len() < 200, "{refusal:?}");
}

#[test]
fn http_errors_come_in_the_json_shape_and_bodies_need_json() {
    let server = ServerProcess::start(&["--no-zenoh"]);
    let json = [("Content-Type", "application/json")];
    let ask = |method: &str, path: &str, headers: &[(&str, &str)], body: &str| {
        let (status, body) = request_with(server.http, method, path, headers, body).unwrap();
        (status, String::from_utf8_lossy(&body).into_owned())
    };
    let (status, body) = ask("POST", "/v1/sessions", &json, r#"{"session_id": "s"}"#);
    assert_eq!(status, 201, "{body}");

    // A browser's plain-text form post acts on nothing.
    let text = [("Content-Type", "text/plain")];
    for (path, body) in [
        ("/v1/sessions/s/close", ""),
        ("/v1/sessions", r#"{"session_id": "t"}"#),
        ("/v1/sessions/s/occupancy", r#"{"points": [[0, 0, 0]]}"#),
    ] {
        let (status, answer) = ask("POST", path, &text, body);
        assert_eq!(status, 415, "{path}: {answer}");
        assert!(answer.contains("Content-Type: application/json"), "{answer}");
    }
    let (status, answer) = ask("POST", "/v1/sessions/s/close", &[], "");
    assert_eq!(status, 415, "{answer}");
    let (_, shown) = ask("GET", "/v1/sessions/s", &[], "");
    assert!(shown.contains(r#""state":"open""#), "{shown}");

    // 404, 405 and 413 as JSON.
    let error =
        |answer: &str| serde_json::from_str::<serde_json::Value>(answer).unwrap()["error"].is_string();
    let (status, answer) = ask("GET", "/v2/nothing", &[], "");
    assert!(status == 404 && error(&answer), "{status} {answer}");
    let (status, answer) = ask("PUT", "/v1/sessions", &json, "{}");
    assert!(
        status == 405 && error(&answer) && answer.contains("PUT"),
        "{status} {answer}"
    );
    let big = format!(r#"{{"points": [{}[0,0,0]]}}"#, "[0,0,0],".repeat(400_000));
    let (status, answer) = ask("POST", "/v1/sessions/s/occupancy", &json, &big);
    assert!(status == 413 && error(&answer), "{status} {answer}");
    let (status, answer) = ask("POST", "/v1/sessions/s/close", &json, "");
    assert_eq!(status, 200, "{answer}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_zenoh_put_on_a_wildcard_key_reaches_no_session_and_publishes_nothing() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let server = ServerProcess::start(&["--zenoh-listen", &endpoint, "--log", "warn"]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    for session in ["a", "b"] {
        client
            .create_session(session, v1::SessionSpec::default())
            .await
            .unwrap();
    }
    let peer = seamap_client::zenoh_peer(&endpoint, &Default::default())
        .await
        .unwrap();
    let rejections = peer.declare_subscriber("seamap/**/rejections").await.unwrap();
    wait_for_subscriber(&peer, "seamap/a/rov1/pose").await;
    // A positive control first: a put on a concrete key is answered on the rejections
    // key, so the server knows this peer's subscriber and an answer to a wildcard put
    // would arrive. Sent again each second until answered (the server may not have had
    // the subscriber's declaration yet).
    let (control, answers) = (&peer, &rejections);
    let mut looks = 0u32;
    wait_until(
        "a put on a concrete key answered",
        Duration::from_secs(10),
        move || {
            let send = looks.is_multiple_of(50);
            looks += 1;
            async move {
                if send {
                    control
                        .put("seamap/a/rov1/pose", b"not a pose".to_vec())
                        .await
                        .unwrap();
                }
                answers.try_recv().unwrap().is_some()
            }
        },
    )
    .await;
    for key in ["seamap/*/rov1/pose", "seamap/a/*/pose", "seamap/**/pose"] {
        peer.put(key, b"not a pose".to_vec()).await.unwrap();
    }
    // Nothing must come, and no event marks that: a bounded pause (time on purpose), the
    // control having shown that answers get through.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert!(
        rejections.try_recv().unwrap().is_none(),
        "a put on a wildcard key was answered"
    );
    // The same put on a concrete key is refused, on that key alone.
    peer.put("seamap/a/rov1/pose", b"not a pose".to_vec())
        .await
        .unwrap();
    let sample = tokio::time::timeout(Duration::from_secs(10), rejections.recv_async())
        .await
        .expect("a rejection")
        .unwrap();
    assert_eq!(sample.key_expr().as_str(), "seamap/a/rov1/rejections");
    let rejection = v1::Rejection::decode(sample.payload().to_bytes().as_ref()).unwrap();
    assert_eq!(
        rejection.reason,
        v1::RejectReason::Malformed as i32,
        "{rejection:?}"
    );
    for session in ["a", "b"] {
        let info = client.get_session(session).await.unwrap();
        assert!(info.vehicles.is_empty(), "{info:?}");
    }
}
