//! `seamap correct`: send a vehicle's corrected navigation to its session — a corrected
//! trajectory from a CSV file, or a new `T_map_odom` from a time on (docs/corrections.md).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use seamap_core::geometry::{Transform, transform_from_xyz_rpy};
use seamap_proto::convert::transform_to_wire;
use seamap_proto::v1;

use crate::Server;

/// What to correct.
#[derive(Debug, Args)]
pub struct CorrectArgs {
    /// The session.
    #[arg(long)]
    session: String,
    /// The vehicle.
    #[arg(long)]
    vehicle: String,
    /// A corrected trajectory: CSV lines `stamp_s,x,y,z,qw,qx,qy,qz` (T_map_vehicle, map
    /// frame, stamps increasing; lines starting with `#` and a header line are skipped).
    #[arg(long, conflicts_with_all = ["alignment_xyz", "from"], required_unless_present = "alignment_xyz")]
    trajectory: Option<PathBuf>,
    /// A new alignment T_map_odom: translation "x,y,z", metres.
    #[arg(long, value_delimiter = ',', num_args = 3, allow_negative_numbers = true)]
    alignment_xyz: Option<Vec<f64>>,
    /// Its yaw, degrees (about the map's z).
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        requires = "alignment_xyz"
    )]
    alignment_yaw_deg: f64,
    /// The first stamp the alignment applies to, seconds [default: the vehicle's whole run].
    #[arg(long, allow_negative_numbers = true, requires = "alignment_xyz")]
    from: Option<f64>,
}

/// Reads a trajectory CSV.
fn read_trajectory(path: &Path) -> anyhow::Result<Vec<v1::StampedTransform>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut poses = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let values: Result<Vec<f64>, _> = line.split(',').map(|v| v.trim().parse::<f64>()).collect();
        let values = match values {
            Ok(values) => values,
            // A header line (only before the first pose).
            Err(_) if poses.is_empty() => continue,
            Err(e) => bail!("{}:{}: {e}", path.display(), n + 1),
        };
        let [stamp_s, x, y, z, qw, qx, qy, qz] = values[..] else {
            bail!(
                "{}:{}: expected 8 values (stamp_s,x,y,z,qw,qx,qy,qz), got {}",
                path.display(),
                n + 1,
                values.len()
            );
        };
        poses.push(v1::StampedTransform {
            stamp_s,
            pose: Some(v1::Transform {
                x,
                y,
                z,
                qw,
                qx,
                qy,
                qz,
            }),
        });
    }
    Ok(poses)
}

/// Sends the correction and prints what it did.
pub async fn run(server: &Server, args: &CorrectArgs) -> anyhow::Result<()> {
    let correction = match (&args.trajectory, &args.alignment_xyz) {
        (Some(path), _) => v1::navigation_correction::Correction::Trajectory(v1::CorrectedTrajectory {
            poses: read_trajectory(path)?,
        }),
        (None, Some(xyz)) => {
            let t: Transform = transform_from_xyz_rpy(
                [xyz[0], xyz[1], xyz[2]],
                [0.0, 0.0, args.alignment_yaw_deg.to_radians()],
            );
            v1::navigation_correction::Correction::Alignment(v1::OdomAlignment {
                from_s: args.from,
                t_map_odom: Some(transform_to_wire(&t)),
            })
        }
        (None, None) => bail!("give --trajectory FILE or --alignment-xyz x,y,z"),
    };
    let mut client = server.connect().await?;
    let answer = client
        .correct_navigation(
            &args.session,
            v1::NavigationCorrection {
                vehicle_id: args.vehicle.clone(),
                correction: Some(correction),
            },
        )
        .await?;
    println!(
        "session {}: vehicle {} corrected, {} keyframes re-integrated, map version {}",
        args.session, args.vehicle, answer.moved, answer.map_version
    );
    Ok(())
}
