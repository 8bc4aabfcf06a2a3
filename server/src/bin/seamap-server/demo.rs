//! `--demo`: a simulated vehicle that creates session `demo` and streams a scene's pass
//! into it at real time through the server's own gRPC ingest, like any other vehicle,
//! rendering each item just before it is due.

use std::net::SocketAddr;

use anyhow::Context;
use seamap_client::SeamapClient;
use seamap_client::ingest::Pace;
use seamap_proto::convert::sensor_message;
use seamap_proto::v1;
use seamap_sim::{PassRender, SensorOptions, scene_by_name_or_path};

/// The demo's session and vehicle.
pub const SESSION: &str = "demo";
const VEHICLE: &str = "rov1";

/// Creates the session, registers the vehicle, and streams the pass as it renders it, so
/// the session answers from the first second.
pub async fn run(grpc: SocketAddr, scene: String) -> anyhow::Result<()> {
    let file = tokio::task::spawn_blocking(move || scene_by_name_or_path(&scene)).await??;
    let mut client = connect(grpc).await?;
    let spec = v1::SessionSpec {
        name: format!("demo: {}", file.name),
        preset: file.preset().into(),
        ..Default::default()
    };
    client
        .create_session(SESSION, spec)
        .await
        .context("creating the demo session")?;
    client
        .register(v1::RegisterVehicleRequest {
            session_id: SESSION.into(),
            vehicle_id: VEHICLE.into(),
            rig_toml: file.vehicle.rig_toml.clone(),
            alignment: None,
            ros2_binding_toml: String::new(),
        })
        .await
        .context("registering the demo vehicle")?;
    tracing::info!(
        session = SESSION,
        scene = %file.name,
        "demo: streaming at real time; query it now (see the README)"
    );
    let items = PassRender::of_scene_file(&file, &SensorOptions::default()).map_while(|item| {
        item.inspect_err(|error| tracing::error!("demo: rendering the pass: {error}"))
            .ok()
    });
    let messages = items.map(|item| sensor_message(VEHICLE, &item));
    let report = client
        .stream(SESSION, messages, Pace::RealTime(1.0), |_| {})
        .await?;
    tracing::info!(
        sent = report.sent,
        accepted = report.last.accepted,
        rejected = report.last.rejected,
        keyframes = report.last.keyframes,
        map_version = report.last.map_version,
        "demo: pass streamed; the map stays up"
    );
    Ok(())
}

/// A client of the server's own gRPC address (loopback when it listens on every address).
/// The demo holds no token: with authentication on, its calls are refused (and logged).
async fn connect(mut grpc: SocketAddr) -> anyhow::Result<SeamapClient> {
    if grpc.ip().is_unspecified() {
        grpc.set_ip([127, 0, 0, 1].into());
    }
    SeamapClient::connect(&format!("http://{grpc}")).await
}
