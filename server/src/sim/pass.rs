//! A vehicle pass past a scene, rendered into the time-ordered messages it would stream.

use crate::error::{FieldError, finite, non_negative, positive};
use crate::geometry::{Transform, transform_from_xyz_rpy};
use crate::sensors::{CameraFrame, RayTable, SonarPing, SonarRole, VehicleRig};
use crate::sim::{PingFormat, Scene, SimRng, SonarNoise, render_mask, render_ping};

/// One message of a vehicle's streams.
#[derive(Debug, Clone)]
pub enum SimMessage {
    /// Navigation pose `T_map_vehicle`.
    Pose {
        /// Seconds.
        stamp: f64,
        /// The pose.
        pose: Transform,
    },
    /// A sonar ping.
    Ping {
        /// Which sonar.
        role: SonarRole,
        /// The ping.
        ping: SonarPing,
    },
    /// A camera frame with its segmentation.
    Camera(CameraFrame),
}

impl SimMessage {
    /// The message's time, seconds.
    pub fn stamp(&self) -> f64 {
        match self {
            SimMessage::Pose { stamp, .. } => *stamp,
            SimMessage::Ping { ping, .. } => ping.stamp(),
            SimMessage::Camera(frame) => frame.stamp(),
        }
    }
}

/// How the pass is flown and sensed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassSettings {
    /// Length, seconds.
    pub duration: f64,
    /// Sideways speed along +y, m/s (0.1).
    pub speed: f64,
    /// Sonar ping rate, Hz (10); the vertical sonar fires 30 ms after the horizontal.
    pub sonar_rate: f64,
    /// Camera rate, Hz (5); 0 for none.
    pub camera_rate: f64,
    /// Pose rate, Hz (50).
    pub pose_rate: f64,
    /// Ping layout.
    pub format: PingFormat,
    /// Ping noise.
    pub noise: SonarNoise,
    /// Seed of every random draw.
    pub seed: u64,
}

impl Default for PassSettings {
    fn default() -> Self {
        Self {
            duration: 6.0,
            speed: 0.1,
            sonar_rate: 10.0,
            camera_rate: 5.0,
            pose_rate: 50.0,
            format: PingFormat::default(),
            noise: SonarNoise::default(),
            seed: 1,
        }
    }
}

/// The vehicle's true pose at time `t` of a pass: strafing along +y from y = −speed·d/2
/// while its heading sways by ±5°.
pub fn pass_pose(settings: &PassSettings, t: f64) -> Transform {
    let y = settings.speed * (t - 0.5 * settings.duration);
    transform_from_xyz_rpy([0.0, y, 0.0], [0.0, 0.0, 5f64.to_radians() * (t / 2.0).sin()])
}

/// Renders a pass into messages sorted by time.
/// Settings must have a finite positive duration, positive sonar and pose rates and a
/// camera rate ≥ 0.
pub fn render_pass(
    scene: &Scene,
    rig: &VehicleRig,
    settings: &PassSettings,
) -> Result<Vec<SimMessage>, FieldError> {
    const WHAT: &str = "pass settings";
    positive(WHAT, "duration", settings.duration)?;
    positive(WHAT, "sonar_rate", settings.sonar_rate)?;
    positive(WHAT, "pose_rate", settings.pose_rate)?;
    finite(WHAT, "speed", settings.speed)?;
    non_negative(WHAT, "camera_rate", settings.camera_rate)?;
    let mut rng = SimRng::new(settings.seed);
    let mut out = Vec::new();
    let ticks = |rate: f64| {
        if rate > 0.0 {
            (settings.duration * rate).floor() as usize
        } else {
            0
        }
    };
    for k in 0..=ticks(settings.pose_rate) {
        let stamp = k as f64 / settings.pose_rate;
        out.push(SimMessage::Pose {
            stamp,
            pose: pass_pose(settings, stamp),
        });
    }
    for k in 0..ticks(settings.sonar_rate) {
        for (role, delay) in [(SonarRole::Horizontal, 0.0), (SonarRole::Vertical, 0.03)] {
            let stamp = k as f64 / settings.sonar_rate + delay;
            let ping = render_ping(
                scene,
                rig.sonar(role),
                &pass_pose(settings, stamp),
                stamp,
                settings.format,
                settings.noise,
                &mut rng,
            )?;
            out.push(SimMessage::Ping { role, ping });
        }
    }
    if let Some(camera) = &rig.camera {
        let rays = RayTable::new(camera.model());
        for k in 0..ticks(settings.camera_rate) {
            let stamp = k as f64 / settings.camera_rate + 0.01;
            let mask = render_mask(scene, camera, &rays, &pass_pose(settings, stamp));
            out.push(SimMessage::Camera(CameraFrame::new(stamp, mask)?));
        }
    }
    out.sort_by(|a, b| a.stamp().total_cmp(&b.stamp()));
    Ok(out)
}
