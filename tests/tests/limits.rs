//! Resource bounds against the real server, as a careless or hostile client would test
//! them: each input that exceeds a bound is refused (or dropped and counted) with the
//! bound and its setting named, the server's resident memory stays under a stated figure
//! (read from `/proc/<pid>/status`), other sessions keep being served, and `/healthz`
//! answers in under 100 ms throughout.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use seamap_client::SeamapClient;
use seamap_client::http::{request, request_with};
use seamap_client::ingest::Pace;
use seamap_core::sensors::{RangeAxis, RgbImage, Samples, SensorData, SonarPing, SonarRole};
use seamap_proto::convert::{rgb_image_to_wire, sensor_message};
use seamap_proto::v1;
use seamap_tests::{
    ServerProcess, demo_messages, free_port, pose_messages, publish_over_zenoh, tank_session,
    wait_for_subscriber, wait_until,
};
use tonic::Code;

const TANK: &str = include_str!("../../deploy/rigs/tank.toml");

/// A fresh directory for one test's files.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("seamap-limits-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A configuration file with these `[limits]` lines.
fn limits_config(dir: &Path, limits: &str) -> PathBuf {
    let path = dir.join("seamap.toml");
    std::fs::write(&path, format!("[limits]\n{limits}\n")).unwrap();
    path
}

fn start(dir: &Path, limits: &str) -> ServerProcess {
    let config = limits_config(dir, limits);
    ServerProcess::start(&[
        "--config",
        config.to_str().unwrap(),
        "--no-zenoh",
        "--log",
        "warn",
    ])
}

/// The server's resident memory, MiB.
fn rss_mib(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS in /proc/<pid>/status");
    kb / 1024.0
}

/// A metric's value from `/metrics` (the full series name, labels included).
fn metric(http: SocketAddr, series: &str) -> f64 {
    let (code, body) = request(http, "GET", "/metrics", "").unwrap();
    assert_eq!(code, 200);
    String::from_utf8(body)
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix(series)?.strip_prefix(' ')?.parse().ok())
        .unwrap_or_else(|| panic!("no series {series} in /metrics"))
}

fn status(error: &anyhow::Error) -> &tonic::Status {
    error
        .downcast_ref::<tonic::Status>()
        .unwrap_or_else(|| panic!("not a gRPC status: {error:#}"))
}

/// Asks `/healthz` every 20 ms on a new connection until dropped; the slowest answer.
struct HealthProbe {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<(usize, Duration)>>,
}

impl HealthProbe {
    fn start(http: SocketAddr) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::spawn(move || {
            let (mut count, mut slowest) = (0, Duration::ZERO);
            while !flag.load(Ordering::Relaxed) {
                let asked = Instant::now();
                let (code, _) = request(http, "GET", "/healthz", "").expect("/healthz answers");
                assert_eq!(code, 200);
                slowest = slowest.max(asked.elapsed());
                count += 1;
                // The probe's period: it samples /healthz's latency, time on purpose.
                std::thread::sleep(Duration::from_millis(20));
            }
            (count, slowest)
        });
        Self {
            stop,
            thread: Some(thread),
        }
    }

    /// Stops it and asserts every answer came in under 100 ms.
    fn check(mut self, during: &str) {
        self.stop.store(true, Ordering::Relaxed);
        let (count, slowest) = self.thread.take().unwrap().join().unwrap();
        assert!(count >= 1, "no health check {during}");
        assert!(
            slowest < Duration::from_millis(100),
            "/healthz took {slowest:?} {during}"
        );
        eprintln!("{count} health checks {during}, slowest {slowest:?}");
    }
}

/// The tank rig with its camera made `width` × `height`.
fn rig_with_camera(width: u32, height: u32) -> String {
    TANK.replace("width = 960", &format!("width = {width}"))
        .replace("height = 540", &format!("height = {height}"))
        .replace("cx = 480.0", &format!("cx = {}.0", width / 2))
        .replace("cy = 270.0", &format!("cy = {}.0", height / 2))
}

/// Streams 2 s of the demo pass as rov1 into `session`, asserting every item is taken;
/// how many there were.
async fn stream_every_item(client: &SeamapClient, session: &str) -> u64 {
    let messages = demo_messages("rov1", 2.0);
    let sent = messages.len() as u64;
    let report = client
        .stream(session, messages, Pace::AsFastAsPossible, |_| {})
        .await
        .unwrap();
    assert_eq!(report.last.accepted, sent, "{:?}", report.rejections);
    sent
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_huge_rig_camera_builds_without_stalling_the_server_or_other_sessions() {
    let dir = scratch("camera");
    let server = start(&dir, &format!("max_camera_pixels = {}", 8192 * 4096));
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    for id in ["big", "other"] {
        client
            .create_session(id, v1::SessionSpec::default())
            .await
            .unwrap();
    }
    client
        .register_vehicle("other", "rov1", TANK, None)
        .await
        .unwrap();

    // An 8192 × 4096 camera (a 256 MB ray table) registers in one session while the
    // other streams and answers, and the server stays healthy.
    let probe = HealthProbe::start(server.http);
    let before = rss_mib(server.pid());
    let registering = {
        let mut client = client.clone();
        tokio::spawn(async move {
            let started = Instant::now();
            let vehicle = client
                .register_vehicle("big", "rov1", &rig_with_camera(8192, 4096), None)
                .await;
            (vehicle, started.elapsed())
        })
    };
    // The other session streams while the ray table is being built: once the server's
    // memory shows it growing (or the registration is over already, failed or not).
    wait_until(
        "the 256 MiB ray table being built",
        Duration::from_secs(60),
        || std::future::ready(registering.is_finished() || rss_mib(server.pid()) > before + 32.0),
    )
    .await;
    let sent = stream_every_item(&client, "other").await;
    let mut slowest_query = Duration::ZERO;
    while !registering.is_finished() {
        let asked = Instant::now();
        client.statistics("other").await.unwrap();
        slowest_query = slowest_query.max(asked.elapsed());
        // The sampling period of the queries timed while the camera registers.
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (vehicle, took) = registering.await.unwrap();
    vehicle.unwrap();
    eprintln!(
        "8192 × 4096 camera registered in {took:?}; other session streamed {sent} items, slowest query {slowest_query:?}"
    );
    assert!(slowest_query < Duration::from_millis(250), "{slowest_query:?}");
    probe.check("while an 8192 × 4096 camera registered");
    let rss = rss_mib(server.pid());
    eprintln!("server RSS {rss:.0} MiB");
    assert!(rss < 512.0, "server RSS {rss:.0} MiB (the ray table is 256 MiB)");
}

/// A 512-beam × 500-bin 8-bit ping (256 kB of samples).
fn big_ping(stamp: f64) -> v1::SensorMessage {
    let beams = 512;
    let bearings = (0..beams)
        .map(|k| (k as f64 / (beams - 1) as f64 - 0.5) * 2.2)
        .collect();
    let ping = SonarPing::new(
        stamp,
        500,
        beams,
        bearings,
        RangeAxis::Uniform {
            start: 0.1,
            resolution: 0.006,
        },
        Samples::U8(vec![7; 500 * beams]),
    )
    .unwrap();
    sensor_message(
        "rov1",
        &SensorData::Ping {
            role: SonarRole::Horizontal,
            ping,
        },
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pings_far_denser_than_the_slop_are_dropped_oldest_first_not_buffered() {
    let dir = scratch("dense");
    let server = start(&dir, "sync_max_items = 16");
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    for id in ["dense", "other"] {
        client
            .create_session(id, v1::SessionSpec::default())
            .await
            .unwrap();
        client.register_vehicle(id, "rov1", TANK, None).await.unwrap();
    }
    let probe = HealthProbe::start(server.http);
    let before = rss_mib(server.pid());
    // 1500 horizontal pings 10 µs apart, no vertical: 384 MB that no set can use.
    const PINGS: usize = 1500;
    let pings: Vec<_> = (0..PINGS).map(|k| big_ping(k as f64 * 1e-5)).collect();
    let dense = {
        let client = client.clone();
        tokio::spawn(async move {
            client
                .stream("dense", pings, Pace::AsFastAsPossible, |_| {})
                .await
        })
    };
    stream_every_item(&client, "other").await;
    let mut peak = rss_mib(server.pid());
    // The peak memory, sampled while the pings come.
    wait_until("the dense pings all sent", Duration::from_secs(300), || {
        let sent = dense.is_finished();
        if !sent {
            peak = peak.max(rss_mib(server.pid()));
        }
        std::future::ready(sent)
    })
    .await;
    let report = dense.await.unwrap().unwrap();
    assert_eq!(
        report.last.accepted, PINGS as u64,
        "the stream goes on: {:?}",
        report.rejections
    );
    let dropped = metric(server.http, "seamap_limit_reached_total{limit=\"sync_buffer\"}");
    assert_eq!(dropped, (PINGS - 16) as f64, "all but the newest 16 dropped");
    eprintln!("RSS {before:.0} MiB before, peak {peak:.0} MiB while 384 MB of pings came");
    // In flight at most: the stream's window (256 items) and the vehicle queue (64).
    assert!(peak < before + 200.0, "RSS {before:.0} → {peak:.0} MiB");
    probe.check("while 1500 dense pings came");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn watchers_are_counted_per_session_and_server_and_a_watcher_that_never_reads_is_ended() {
    let dir = scratch("watchers");
    let server = start(
        &dir,
        "max_watchers = 5\nmax_watchers_per_session = 3\nwatch_backlog_bytes = 65536",
    );
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    for id in ["a", "b", "c"] {
        client
            .create_session(id, v1::SessionSpec::default())
            .await
            .unwrap();
    }
    let mut held = Vec::new();
    for _ in 0..3 {
        held.push(client.watch("a", 0).await.unwrap());
    }
    let refused = client.watch("a", 0).await.unwrap_err();
    let s = status(&refused);
    assert_eq!(s.code(), Code::ResourceExhausted, "{s:?}");
    assert!(
        s.message().contains("limits.max_watchers_per_session is 3"),
        "{s:?}"
    );
    for _ in 0..2 {
        held.push(client.watch("b", 0).await.unwrap());
    }
    let refused = client.watch("b", 0).await.unwrap_err();
    assert!(
        status(&refused).message().contains("limits.max_watchers is 5"),
        "{refused:#}"
    );
    assert_eq!(metric(server.http, "seamap_watchers"), 5.0);
    // A watcher that goes away gives its place back.
    held.truncate(4);
    wait_until(
        "the departed watcher's place given back",
        Duration::from_secs(5),
        || std::future::ready(metric(server.http, "seamap_watchers") == 4.0),
    )
    .await;
    drop(held);

    // A newcomer's client (HTTP/2's default 64 kB window) that never reads its watch.
    let channel = tonic::transport::Endpoint::from_shared(server.grpc_url())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut idle = v1::map_client::MapClient::new(channel)
        .watch(v1::WatchRequest {
            session_id: "c".into(),
            from_version: 0,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    client.register_vehicle("c", "rov1", TANK, None).await.unwrap();
    let messages = demo_messages("rov1", 6.0);
    client
        .stream("c", messages, Pace::AsFastAsPossible, |_| {})
        .await
        .unwrap();
    let version = client.statistics("c").await.unwrap().map_version;
    assert!(version >= 8, "{version} inserts");
    let mut read = 0;
    let ended = loop {
        match idle.message().await {
            Ok(Some(_)) => read += 1,
            Ok(None) => panic!("the watch ended without a status after {read} deltas"),
            Err(status) => break status,
        }
    };
    assert_eq!(ended.code(), Code::ResourceExhausted, "{ended:?}");
    assert!(
        ended.message().contains("limits.watch_backlog_bytes = 65536")
            && ended.message().contains("watch again with from_version = "),
        "{ended:?}"
    );
    eprintln!(
        "the idle watcher read {read} of {version} deltas before: {}",
        ended.message()
    );
    assert!(metric(server.http, "seamap_limit_reached_total{limit=\"watch_backlog\"}") >= 1.0);
}

/// Items `rov1` of `session` has had taken.
async fn received(client: &mut SeamapClient, session: &str) -> u64 {
    let info = client.get_session(session).await.unwrap();
    info.vehicles[0].counters.unwrap().received
}

/// Zenoh ingest: a session whose queues are full holds back only the Zenoh link that
/// feeds it. One peer floods `busy` (queues of one item, one fusion worker); another
/// peer's poses for `calm` are all taken at once, while `busy` is still backed up.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_zenoh_a_backed_up_session_holds_back_no_other() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let server = ServerProcess::start(&[
        "--zenoh-listen",
        &endpoint,
        "--vehicle-queue",
        "1",
        "--fusion-workers",
        "1",
        "--log",
        "warn",
    ]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    for id in ["busy", "calm"] {
        tank_session(&mut client, id, "rov1").await;
    }
    let flood = demo_messages("rov1", 30.0);
    let flood_len = flood.len() as u64;
    let busy_peer = seamap_client::zenoh_peer(&endpoint, &Default::default())
        .await
        .unwrap();
    let calm_peer = seamap_client::zenoh_peer(&endpoint, &Default::default())
        .await
        .unwrap();
    wait_for_subscriber(&busy_peer, "seamap/busy/rov1/pose").await;
    wait_for_subscriber(&calm_peer, "seamap/calm/rov1/pose").await;
    let flooding = tokio::spawn(async move { publish_over_zenoh(&busy_peer, "busy", &flood).await });
    // Whether `session`'s rov1 has had at least `n` items taken: a condition to wait on.
    let watching = client.clone();
    let taken = move |session: &'static str, n: u64| {
        let mut client = watching.clone();
        async move { received(&mut client, session).await >= n }
    };
    wait_until("busy taking 100 items", Duration::from_secs(120), || {
        taken("busy", 100)
    })
    .await;
    let t0 = Instant::now();
    publish_over_zenoh(&calm_peer, "calm", &pose_messages("rov1", 20)).await;
    wait_until(
        "calm's poses taken",
        Duration::from_secs(10).saturating_sub(t0.elapsed()),
        || taken("calm", 20),
    )
    .await;
    let calm_took = t0.elapsed();
    let busy_then = received(&mut client, "busy").await;
    println!("calm's 20 poses taken in {calm_took:?} while busy had taken {busy_then} of {flood_len}");
    assert!(
        busy_then < flood_len && !flooding.is_finished(),
        "busy caught up before calm was served: the test shows nothing"
    );
    assert!(calm_took < Duration::from_secs(1), "{calm_took:?}");
    // Held back, nothing lost: every flooded item is taken in the end.
    flooding.await.unwrap();
    wait_until("busy's items all arriving", Duration::from_secs(120), || {
        taken("busy", flood_len)
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_map_refuses_ingest_and_keeps_answering_queries() {
    let dir = scratch("map");
    let server = start(&dir, "max_map_bytes = 200000");
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    client
        .create_session("full", v1::SessionSpec::default())
        .await
        .unwrap();
    client.register_vehicle("full", "rov1", TANK, None).await.unwrap();
    let report = client
        .stream("full", demo_messages("rov1", 6.0), Pace::AsFastAsPossible, |_| {})
        .await
        .unwrap();
    let full = report
        .rejections
        .iter()
        .find(|r| r.reason == v1::RejectReason::ResourceExhausted as i32)
        .unwrap_or_else(|| panic!("no refusal for the full map: {:?}", report.rejections));
    assert!(
        full.message.contains("limits.max_map_bytes is 200000"),
        "{full:?}"
    );
    assert!(full.message.contains("queries go on"), "{full:?}");
    let stats = client.statistics("full").await.unwrap();
    eprintln!(
        "map at {} bytes after {} inserts; {} items refused",
        stats.memory_bytes,
        stats.map_version,
        report.rejections.len()
    );
    // Past the limit nothing more is inserted: at most the one insert that crossed it.
    assert!(
        stats.memory_bytes >= 200_000 && stats.memory_bytes < 400_000,
        "{stats:?}"
    );
    let answer = client
        .occupancy_at("full", &[seamap_core::geometry::Point::new(2.0, 0.0, -0.3)])
        .await
        .unwrap();
    assert_eq!(answer.map_version, stats.map_version);
    assert!(metric(server.http, "seamap_limit_reached_total{limit=\"map_bytes\"}") >= 1.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_image_larger_than_the_rig_camera_is_refused_from_its_header_before_decoding() {
    let dir = scratch("image");
    let server = start(&dir, "");
    let client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    let mut c = client.clone();
    c.create_session("s", v1::SessionSpec::default()).await.unwrap();
    c.register_vehicle("s", "rov1", TANK, None).await.unwrap();
    // A camera past the rig limit: refused at once, before anything is built.
    let asked = Instant::now();
    let refused = c
        .register_vehicle("s", "rov2", &rig_with_camera(8192, 4096), None)
        .await
        .unwrap_err();
    let s = status(&refused);
    assert_eq!(s.code(), Code::ResourceExhausted, "{s:?}");
    assert!(
        s.message().contains("8192 × 4096 = 33554432 pixels")
            && s.message().contains("limits.max_camera_pixels is 8294400"),
        "{s:?}"
    );
    assert!(asked.elapsed() < Duration::from_secs(1));
    assert_eq!(
        metric(server.http, "seamap_limit_reached_total{limit=\"camera_pixels\"}"),
        1.0
    );
    // The same over HTTP: 429 in the API's error shape.
    let body = serde_json::json!({"vehicle_id": "rov2", "rig_toml": rig_with_camera(3841, 2160)});
    let (code, answer) = request(server.http, "POST", "/v1/sessions/s/vehicles", &body.to_string()).unwrap();
    assert_eq!(code, 429, "{}", String::from_utf8_lossy(&answer));
    assert!(String::from_utf8_lossy(&answer).contains("limits.max_camera_pixels"));

    // A PNG of 8192 × 4096 black pixels: 100 MB decoded, some 100 kB encoded.
    let huge = rgb_image_to_wire(&RgbImage::new(8192, 4096, vec![0; 3 * 8192 * 4096]).unwrap());
    eprintln!("the 8192 × 4096 PNG is {} bytes", huge.data.len());
    let frame = |image: v1::Image| v1::SensorMessage {
        vehicle_id: "rov1".into(),
        payload: Some(v1::sensor_message::Payload::CameraFrame(v1::CameraFrame {
            stamp_s: 1.0,
            mask: None,
            image: Some(image),
        })),
    };
    let probe = HealthProbe::start(server.http);
    let before = rss_mib(server.pid());
    // Its header says so: refused against the rig's camera.
    let honest = frame(huge.clone());
    // It claims the camera's size: the PNG's own header gives it away.
    let lying = frame(v1::Image {
        width: 960,
        height: 540,
        ..huge
    });
    let items: Vec<_> = std::iter::repeat_n([honest, lying], 10).flatten().collect();
    let report = client
        .stream("s", items, Pace::AsFastAsPossible, |_| {})
        .await
        .unwrap();
    assert_eq!(report.rejections.len(), 20, "{:?}", report.rejections);
    for pair in report.rejections.chunks(2) {
        assert!(
            pair[0]
                .message
                .contains("image is 8192 × 4096 pixels, the rig's camera is 960 × 540; not decoded"),
            "{:?}",
            pair[0]
        );
        assert!(
            pair[1]
                .message
                .contains("8192 × 4096 exceeds 518400 pixels; not decoded"),
            "{:?}",
            pair[1]
        );
    }
    let after = rss_mib(server.pid());
    eprintln!("RSS {before:.0} → {after:.0} MiB over 20 such frames");
    assert!(after < before + 64.0, "RSS {before:.0} → {after:.0} MiB");
    probe.check("while 8192 × 4096 PNGs came");
}

/// Whether the server closed a connection (reads end or fail) within `wait`.
fn closed_within(mut stream: &TcpStream, wait: Duration) -> bool {
    stream.set_read_timeout(Some(wait)).unwrap();
    let mut buf = [0_u8; 256];
    loop {
        match stream.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => continue, // an error response, then the close
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return false;
            }
            Err(_) => return true,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_clients_are_cut_off_and_oversized_headers_bodies_and_stream_counts_refused() {
    let dir = scratch("slow");
    let server = start(
        &dir,
        "header_read_timeout_s = 1.0\nmax_header_bytes = 8192\nmax_streams_per_connection = 4\nhttp_max_body_bytes = 65536",
    );
    let probe = HealthProbe::start(server.http);
    // Slow loris: 140 connections to each port that start a request and never finish it.
    let mut loris = Vec::new();
    for _ in 0..140 {
        let mut http = TcpStream::connect(server.http).unwrap();
        http.write_all(b"GET /healthz HTTP/1.1\r\nHost: seamap\r\nX-Slow: ")
            .unwrap();
        loris.push(http);
        let mut grpc = TcpStream::connect(server.grpc).unwrap();
        grpc.write_all(b"PRI * HTTP/2.0\r\n").unwrap(); // half a preface
        loris.push(grpc);
    }
    // Time on purpose: each must be cut off once header_read_timeout_s (1 s) is over.
    std::thread::sleep(Duration::from_millis(1500));
    let open = loris
        .iter()
        .filter(|s| !closed_within(s, Duration::from_millis(500)))
        .count();
    assert_eq!(open, 0, "{open} of 280 slow connections still open after 2 s");

    // A header block over the limit: 431, and the server goes on.
    let mut big = TcpStream::connect(server.http).unwrap();
    let header = format!(
        "GET /healthz HTTP/1.1\r\nHost: seamap\r\nX-Big: {}\r\n\r\n",
        "x".repeat(20_000)
    );
    let _ = big.write_all(header.as_bytes());
    let mut answer = String::new();
    let _ = big.read_to_string(&mut answer);
    assert!(answer.starts_with("HTTP/1.1 431"), "{answer:?}");
    // A body over the limit: 413 in the API's JSON shape.
    let body = format!(r#"{{"session_id": "{}"}}"#, "x".repeat(70_000));
    let (code, answer) = request_with(
        server.http,
        "POST",
        "/v1/sessions",
        &[("Content-Type", "application/json")],
        &body,
    )
    .unwrap();
    assert_eq!(code, 413, "{}", String::from_utf8_lossy(&answer));
    assert!(String::from_utf8_lossy(&answer).contains("\"error\""));

    // gRPC metadata over the limit is refused; the connection's next call works.
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    client
        .create_session("s", v1::SessionSpec::default())
        .await
        .unwrap();
    let mut request = tonic::Request::new(v1::SessionRequest {
        session_id: "s".into(),
    });
    request
        .metadata_mut()
        .insert("x-big", "x".repeat(20_000).parse().unwrap());
    let refused = v1::sessions_client::SessionsClient::new(client.channel())
        .get_session(request)
        .await;
    assert!(refused.is_err(), "a 20 kB header block was taken");
    client.get_session("s").await.unwrap();

    // Four calls at once per connection: a fifth waits until one ends.
    let mut watches = Vec::new();
    for _ in 0..4 {
        watches.push(client.watch("s", 0).await.unwrap());
    }
    let fifth = tokio::time::timeout(Duration::from_millis(1000), client.get_session("s")).await;
    assert!(fifth.is_err(), "a fifth call on the connection was not held back");
    let mut fresh = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    fresh.get_session("s").await.unwrap();
    watches.pop();
    tokio::time::timeout(Duration::from_secs(5), client.get_session("s"))
        .await
        .expect("the call goes once a stream ends")
        .unwrap();
    probe.check("while slow and oversized clients came");
}
