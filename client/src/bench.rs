//! `seamap bench`: the load generator. Streams a simulated pass from several vehicles
//! into one session at real time, then times point queries over gRPC and Zenoh. Runs
//! against a real server; every figure it prints is measured there and then.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use prost::Message;
use seamap_client::SeamapClient;
use seamap_client::ingest::Pace;
use seamap_core::geometry::Point;
use seamap_core::sensors::SensorData;
use seamap_proto::convert::sensor_message;
use seamap_proto::v1;
use seamap_sim::{SensorOptions, render_scene_pass, scene_by_name_or_path};
use tokio::sync::watch;

use crate::Server;
use crate::progress::StageBar;

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// The server's HTTP address, for its metrics (latency histograms); plain HTTP only:
    /// where it cannot be read (TLS, a token), the histograms are left out.
    #[arg(long, default_value = "127.0.0.1:8080")]
    http: String,
    /// A Zenoh endpoint of the server, e.g. tcp/127.0.0.1:7447 (omit to skip Zenoh).
    #[arg(long)]
    zenoh: Option<String>,
    /// Vehicles streaming into the session at once.
    #[arg(long, default_value_t = 4)]
    vehicles: usize,
    /// Seconds of the pass each vehicle streams, at real time.
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// The scene each vehicle flies (its own copy, 10 m apart).
    #[arg(long, default_value = "tank_single_disk")]
    scene: String,
    /// Stream as fast as the server takes it instead of at real time (capacity, not load).
    #[arg(long)]
    fast: bool,
    /// Calls per query size.
    #[arg(long, default_value_t = 500)]
    queries: usize,
}

pub async fn run(server: &Server, args: &BenchArgs) -> anyhow::Result<()> {
    let mut bar = StageBar::new();
    let file = scene_by_name_or_path(&args.scene)?;
    let sensing = SensorOptions::default();
    let pass = render_scene_pass(&file, &sensing, &mut |d, t| bar.update("rendering", d, t))?;
    bar.finish();
    let first = pass.first().map_or(0.0, |m| m.stamp());
    let pass: Vec<_> = pass
        .into_iter()
        .filter(|m| m.stamp() - first < args.seconds)
        .collect();
    let mut client = server.connect().await?;
    let session = format!("bench-{}", std::process::id());
    client
        .create_session(
            &session,
            v1::SessionSpec {
                preset: file.preset().into(),
                ..Default::default()
            },
        )
        .await?;
    let mut streams = Vec::new();
    for k in 0..args.vehicles {
        let vehicle = format!("rov{}", k + 1);
        let alignment = v1::Transform {
            x: 10.0 * k as f64,
            qw: 1.0,
            ..Default::default()
        };
        client
            .register_vehicle(&session, &vehicle, &file.vehicle.rig_toml, Some(alignment))
            .await?;
        let messages: Vec<v1::SensorMessage> =
            pass.iter().map(|item| sensor_message(&vehicle, item)).collect();
        streams.push(messages);
    }
    let per_vehicle = streams[0].len();
    let pings = pass
        .iter()
        .filter(|item| matches!(item, SensorData::Ping { .. }))
        .count();
    let pace = if args.fast {
        Pace::AsFastAsPossible
    } else {
        Pace::RealTime(1.0)
    };
    println!(
        "ingest: {} vehicles × {per_vehicle} messages ({pings} pings of 512 × 500 u8, frames with masks, poses): {:.0} s of data {}",
        args.vehicles,
        args.seconds,
        if args.fast {
            "as fast as the server takes it"
        } else {
            "at real time"
        }
    );
    let http: SocketAddr = args
        .http
        .parse()
        .with_context(|| format!("--http {:?}", args.http))?;
    let before = metrics(http).await;
    let started = Instant::now();
    let (stop, stopped) = watch::channel(false);
    let sampler = tokio::spawn(max_queue_depth(client.clone(), session.clone(), stopped));
    let mut running = Vec::new();
    for messages in streams {
        let client = client.clone();
        let session = session.clone();
        running.push(tokio::spawn(async move {
            client.stream(&session, messages, pace, |_| {}).await
        }));
    }
    let (mut sent, mut accepted, mut rejected, mut keyframes) = (0, 0, 0, 0);
    for r in running {
        let report = r.await??;
        sent += report.sent;
        accepted += report.last.accepted;
        rejected += report.last.rejected;
        keyframes += report.last.keyframes;
    }
    let elapsed = started.elapsed().as_secs_f64();
    let _ = stop.send(true);
    let max_depth = sampler.await??;
    let after = metrics(http).await;
    println!(
        "  sent {sent}, accepted {accepted}, rejected {rejected}, unanswered {}; {keyframes} keyframes in {elapsed:.1} s = {:.1} keyframes/s",
        sent - accepted - rejected,
        keyframes as f64 / elapsed
    );
    println!(
        "  {:.0} messages/s, {:.0} pings/s: {:.2} × real time for {} vehicles",
        sent as f64 / elapsed,
        (pings * args.vehicles) as f64 / elapsed,
        args.seconds / elapsed,
        args.vehicles
    );
    println!("  deepest vehicle queue, sampled every 100 ms: {max_depth} items");
    let histograms = match (before, after) {
        (Ok(before), Ok(after)) => Some((before, after)),
        (Err(error), _) | (_, Err(error)) => {
            println!("  server histograms left out: {error:#}");
            None
        }
    };
    for (name, label) in [
        ("seamap_ping_to_map_seconds", "ping in → map updated"),
        ("seamap_map_insert_seconds", "map insert"),
        ("seamap_fusion_batch_seconds", "fusion batch"),
    ] {
        let Some((before, after)) = &histograms else { break };
        let h = histogram_delta(before, after, name);
        println!(
            "  {label}: p50 {:.1} ms, p99 {:.1} ms over {} samples (server histogram, interpolated in its buckets)",
            1e3 * quantile(&h, 0.5),
            1e3 * quantile(&h, 0.99),
            h.last().map_or(0.0, |b| b.1)
        );
    }

    client.close_session(&session).await?;
    let stats = client.statistics(&session).await?;
    let (lo, hi) = (
        stats.bounds_min.context("the map is empty")?,
        stats.bounds_max.context("the map is empty")?,
    );
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut points = |n: usize| -> Vec<Point> {
        (0..n)
            .map(|_| {
                Point::new(
                    lo.x + (hi.x - lo.x) * uniform(),
                    lo.y + (hi.y - lo.y) * uniform(),
                    lo.z + (hi.z - lo.z) * uniform(),
                )
            })
            .collect()
    };
    println!(
        "queries on the {}-voxel map, {} calls per size, one at a time:",
        stats.known, args.queries
    );
    for n in [1, 10_000] {
        let batch = points(n);
        let mut times = Vec::with_capacity(args.queries);
        for _ in 0..args.queries {
            let t0 = Instant::now();
            let answer = client.occupancy_at(&session, &batch).await?;
            times.push(t0.elapsed());
            anyhow::ensure!(answer.voxels.map_or(0, |v| v.state.len()) == n, "short answer");
        }
        report_latency(&format!("  gRPC {n} point(s)"), &mut times);
    }
    // Planner queries: the first builds the session's clearance fields (timed alone).
    let t0 = Instant::now();
    client
        .clearance(&session, &points(1), v1::Obstacles::Occupied)
        .await?;
    println!(
        "  first clearance query (builds the fields): {:.1} ms",
        1e3 * t0.elapsed().as_secs_f64()
    );
    for n in [1, 10_000] {
        let batch = points(n);
        let mut times = Vec::with_capacity(args.queries);
        for _ in 0..args.queries {
            let t0 = Instant::now();
            let answer = client
                .clearance(&session, &batch, v1::Obstacles::Occupied)
                .await?;
            times.push(t0.elapsed());
            anyhow::ensure!(answer.distance_m.len() == n, "short answer");
        }
        report_latency(&format!("  gRPC clearance, {n} point(s)"), &mut times);
    }
    // A 20 m path with a 0.4 m radius through the middle of the map, along x.
    let mid = Point::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), 0.5 * (lo.z + hi.z));
    let path = [
        Point::new(mid.x - 10.0, mid.y, mid.z),
        Point::new(mid.x + 10.0, mid.y, mid.z),
    ];
    let mut times = Vec::with_capacity(args.queries);
    let mut tube = 0;
    for _ in 0..args.queries {
        let t0 = Instant::now();
        let answer = client
            .check_path(&session, &path, 0.4, v1::Obstacles::Occupied)
            .await?;
        times.push(t0.elapsed());
        tube = answer.tube_voxels;
    }
    report_latency(
        &format!("  gRPC check_path, 20 m at 0.4 m ({tube} tube voxels)"),
        &mut times,
    );
    if let Some(endpoint) = &args.zenoh {
        let peer = seamap_client::zenoh_peer(endpoint, &server.zenoh_login()).await?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        let key = format!("seamap/{session}/map/occupancy");
        for n in [1, 10_000] {
            let request = v1::OccupancyRequest {
                session_id: session.clone(),
                xyz_m: points(n).iter().flat_map(|p| [p.x, p.y, p.z]).collect(),
            }
            .encode_to_vec();
            let mut times = Vec::with_capacity(args.queries);
            for _ in 0..args.queries {
                let t0 = Instant::now();
                let replies = peer
                    .get(&key)
                    .payload(request.clone())
                    .await
                    .map_err(|e| anyhow::anyhow!("zenoh get: {e}"))?;
                let reply = replies
                    .recv_async()
                    .await
                    .map_err(|e| anyhow::anyhow!("no Zenoh reply: {e}"))?;
                let sample = reply.result().map_err(|e| anyhow::anyhow!("{e:?}"))?;
                times.push(t0.elapsed());
                let answer = v1::OccupancyResponse::decode(sample.payload().to_bytes().as_ref())?;
                anyhow::ensure!(answer.voxels.map_or(0, |v| v.state.len()) == n, "short answer");
            }
            report_latency(&format!("  Zenoh {n} point(s)"), &mut times);
        }
    }
    client.delete_session(&session).await?;
    Ok(())
}

/// The deepest any of the session's vehicle queues got, polled until `stop`.
async fn max_queue_depth(
    mut client: SeamapClient,
    session: String,
    mut stop: watch::Receiver<bool>,
) -> anyhow::Result<u64> {
    let mut deepest = 0;
    while !*stop.borrow() {
        let info = client.get_session(&session).await?;
        for v in &info.vehicles {
            deepest = deepest.max(v.counters.unwrap_or_default().queue_depth);
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            _ = stop.changed() => {}
        }
    }
    Ok(deepest)
}

/// The server's metrics text.
async fn metrics(http: SocketAddr) -> anyhow::Result<String> {
    let (status, body) =
        tokio::task::spawn_blocking(move || seamap_client::http::request(http, "GET", "/metrics", ""))
            .await?
            .with_context(|| format!("GET http://{http}/metrics"))?;
    anyhow::ensure!(status == 200, "GET /metrics answered {status}");
    Ok(String::from_utf8_lossy(&body).into_owned())
}

/// A histogram's cumulative `(upper bound, count)` buckets in a metrics text.
fn buckets(text: &str, name: &str) -> Vec<(f64, f64)> {
    let prefix = format!("{name}_bucket{{le=\"");
    text.lines()
        .filter_map(|line| {
            let rest = line.strip_prefix(&prefix)?;
            let (bound, count) = rest.split_once("\"} ")?;
            let bound = if bound == "+Inf" {
                f64::INFINITY
            } else {
                bound.parse().ok()?
            };
            Some((bound, count.parse().ok()?))
        })
        .collect()
}

/// The buckets' counts between two scrapes.
fn histogram_delta(before: &str, after: &str, name: &str) -> Vec<(f64, f64)> {
    let old = buckets(before, name);
    buckets(after, name)
        .into_iter()
        .map(|(bound, count)| {
            let earlier = old.iter().find(|(b, _)| *b == bound).map_or(0.0, |(_, c)| *c);
            (bound, count - earlier)
        })
        .collect()
}

/// The `q` quantile of cumulative buckets, linear within a bucket (Prometheus's
/// `histogram_quantile`); NaN without observations.
fn quantile(buckets: &[(f64, f64)], q: f64) -> f64 {
    let total = buckets.last().map_or(0.0, |b| b.1);
    if total == 0.0 {
        return f64::NAN;
    }
    let rank = q * total;
    let mut lower = (0.0, 0.0);
    for &(bound, count) in buckets {
        if count >= rank {
            if bound.is_infinite() {
                return lower.0;
            }
            let inside = count - lower.1;
            let fraction = if inside > 0.0 {
                (rank - lower.1) / inside
            } else {
                1.0
            };
            return lower.0 + (bound - lower.0) * fraction;
        }
        lower = (bound, count);
    }
    lower.0
}

/// Prints p50 / p99 / max of call times.
fn report_latency(label: &str, times: &mut [Duration]) {
    times.sort();
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize].as_secs_f64() * 1e3;
    println!(
        "{label}: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        at(0.5),
        at(0.99),
        at(1.0)
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_within_buckets() {
        let h = [(0.1, 0.0), (0.2, 50.0), (0.5, 100.0), (f64::INFINITY, 100.0)];
        assert!((quantile(&h, 0.5) - 0.2).abs() < 1e-12);
        assert!((quantile(&h, 0.25) - 0.15).abs() < 1e-12);
        assert!((quantile(&h, 0.99) - 0.494).abs() < 1e-12);
        assert!(quantile(&[], 0.5).is_nan());
        let text = "x_bucket{le=\"0.1\"} 3\nx_bucket{le=\"+Inf\"} 4\nx_sum 1\n";
        assert_eq!(buckets(text, "x"), vec![(0.1, 3.0), (f64::INFINITY, 4.0)]);
    }
}
