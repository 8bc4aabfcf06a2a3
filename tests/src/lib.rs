//! Shared helpers of seamap's end-to-end tests: drive simulated vehicle passes through the
//! same pipeline the service runs, with the rigs shipped in `deploy/rigs/`.

use std::path::PathBuf;
use std::sync::Arc;

use seamap::fusion::{FusedCloud, Fuser, FusionParams};
use seamap::sensors::VehicleRig;
use seamap::session::{PipelineStats, VehiclePipeline};
use seamap::sim::SimMessage;

/// A rig shipped in `deploy/rigs/`, read from its file.
pub fn shipped_rig(name: &str) -> VehicleRig {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/rigs")
        .join(format!("{name}.toml"));
    VehicleRig::from_toml_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Streams messages through one vehicle pipeline; returns the keyframe clouds and counts.
pub fn run_pipeline(
    rig: VehicleRig,
    params: FusionParams,
    messages: impl IntoIterator<Item = SimMessage>,
) -> (Vec<FusedCloud>, PipelineStats) {
    let mut pipeline = VehiclePipeline::new(Arc::new(Fuser::new(rig, params).expect("valid parameters")));
    let mut clouds = Vec::new();
    for message in messages {
        let out = push(&mut pipeline, message).expect("simulated messages are valid");
        clouds.extend(out);
    }
    clouds.extend(pipeline.finish());
    (clouds, pipeline.stats())
}

/// Pushes one message into a pipeline.
pub fn push(
    pipeline: &mut VehiclePipeline,
    message: SimMessage,
) -> Result<Vec<FusedCloud>, seamap::session::IngestError> {
    match message {
        SimMessage::Pose { stamp, pose } => pipeline.push_pose(stamp, pose),
        SimMessage::Ping { role, ping } => pipeline.push_ping(role, ping),
        SimMessage::Camera(frame) => pipeline.push_camera(frame),
    }
}

/// Sorted distances from points to the scene's true surfaces.
pub fn sorted_errors<'a>(
    scene: &seamap::sim::Scene,
    points: impl Iterator<Item = &'a seamap::fusion::FusedPoint>,
) -> Vec<f64> {
    let mut e: Vec<f64> = points.map(|p| scene.distance_to_surface(&p.position)).collect();
    e.sort_by(f64::total_cmp);
    e
}

/// The `q` quantile of sorted values.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}
