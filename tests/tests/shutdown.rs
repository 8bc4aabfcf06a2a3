//! Stopping the real server: SIGTERM with a watcher connected ends the watch and exits 0
//! at once, rather than waiting for a stream that never ends; a sender that keeps its
//! ingest stream open gets its final answer, and the server does not wait for it.

use std::time::{Duration, Instant};

use seamap_client::SeamapClient;
use seamap_proto::v1;
use seamap_tests::ServerProcess;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_with_an_idle_watch_open_exits_cleanly_and_ends_the_watch() {
    let mut server = ServerProcess::start(&["--no-zenoh", "--log", "warn"]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    client
        .create_session("idle", v1::SessionSpec::default())
        .await
        .unwrap();
    let mut deltas = client.watch("idle", 0).await.unwrap();
    // The watch is open and idle: nothing is mapped, so nothing comes.
    let idle = tokio::time::timeout(Duration::from_millis(300), deltas.message()).await;
    assert!(idle.is_err(), "an empty map sends nothing: {idle:?}");

    let started = Instant::now();
    let status = tokio::task::spawn_blocking(move || server.terminate(Duration::from_secs(15)))
        .await
        .unwrap()
        .expect("the server exits within 15 s of SIGTERM");
    assert!(status.success(), "{status}");
    assert!(started.elapsed() < Duration::from_secs(15));
    // The watcher sees its stream end (or the connection go), not silence.
    let end = tokio::time::timeout(Duration::from_secs(5), deltas.message())
        .await
        .expect("the watch ends");
    assert!(!matches!(end, Ok(Some(_))), "{end:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_left_open_gets_its_final_answer_and_the_server_exits_without_waiting_out_the_grace() {
    let mut server = ServerProcess::start(&["--no-zenoh", "--log", "error", "--shutdown-grace", "20"]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    client
        .create_session("busy", v1::SessionSpec::default())
        .await
        .unwrap();
    // An ingest stream the client never ends.
    let (requests, outbound) = tokio::sync::mpsc::channel::<v1::IngestRequest>(1);
    let mut ingest = v1::ingest_client::IngestClient::new(client.channel());
    let mut responses = ingest
        .stream(tokio_stream::wrappers::ReceiverStream::new(outbound))
        .await
        .unwrap()
        .into_inner();
    let started = Instant::now();
    let status = tokio::task::spawn_blocking(move || server.terminate(Duration::from_secs(15)))
        .await
        .unwrap()
        .expect("the server exits");
    let waited = started.elapsed();
    assert!(status.success(), "{status}");
    assert!(
        waited < Duration::from_secs(5),
        "exited after {waited:?}: the open stream was ended, not waited for"
    );
    let mut last = None;
    while let Ok(Some(response)) = responses.message().await {
        last = Some(response);
    }
    assert!(last.as_ref().is_some_and(|r| r.r#final), "{last:?}");
    drop(requests);
}
