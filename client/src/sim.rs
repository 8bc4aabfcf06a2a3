//! `seamap sim`: renders a scene's pass and writes its streams as a recording.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use seamap_core::sensors::SensorData;
use seamap_proto::recording::RecordingWriter;
use seamap_proto::v1::RecordingHeader;
use seamap_sim::{SensorOptions, render_scene_pass, scene_by_name_or_path};

use crate::progress::StageBar;

#[derive(Debug, Args)]
pub struct SimArgs {
    /// A shipped scene (tank_single_disk, tank_double_disk, marina_pier) or a scene file.
    #[arg(long, default_value = "tank_single_disk")]
    scene: String,
    /// The recording to write (conventionally `.smrec`).
    #[arg(long)]
    out: PathBuf,
    /// The vehicle id the messages carry.
    #[arg(long, default_value = "rov1")]
    vehicle_id: String,
    /// Leave the camera's colour images out (masks only): about a tenth of the size.
    #[arg(long)]
    masks_only: bool,
}

pub fn run(args: &SimArgs) -> anyhow::Result<()> {
    let file = scene_by_name_or_path(&args.scene)?;
    let started = Instant::now();
    let mut bar = StageBar::new();
    let sensing = SensorOptions {
        images: !args.masks_only,
        ..SensorOptions::default()
    };
    let messages = render_scene_pass(&file, &sensing, &mut |done, total| {
        bar.update("rendering", done, total)
    })?;
    let header = RecordingHeader {
        source: file.name.clone(),
        seed: file.seed,
        vehicle_id: args.vehicle_id.clone(),
        rig_toml: file.vehicle.rig_toml.clone(),
    };
    let out = std::fs::File::create(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut writer = RecordingWriter::new(std::io::BufWriter::new(out), &header)?;
    for (k, m) in messages.iter().enumerate() {
        if k % 64 == 0 {
            bar.update("writing", k, messages.len());
        }
        writer.write_item(m)?;
    }
    writer.finish()?;
    bar.finish();
    let count = |f: fn(&SensorData) -> bool| messages.iter().filter(|m| f(m)).count();
    let bytes = std::fs::metadata(&args.out)?.len();
    eprintln!(
        "wrote {} messages ({} pings, {} camera frames, {} poses) of scene {} to {}: {:.1} MB in {:.1} s",
        messages.len(),
        count(|m| matches!(m, SensorData::Ping { .. })),
        count(|m| matches!(m, SensorData::Camera { .. })),
        count(|m| matches!(m, SensorData::Pose { .. })),
        file.name,
        args.out.display(),
        bytes as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
