//! A vehicle pass past a scene, rendered into the time-ordered messages it would stream.

use crate::{
    DetectorModel, ImageModel, PingFormat, Scene, SceneFile, SonarNoise, render_camera_frame, render_ping,
};
use seamap_core::error::{FieldError, finite, non_negative, positive};
use seamap_core::geometry::{Transform, transform_from_xyz_rpy};
use seamap_core::rng::SeededRng;
use seamap_core::sensors::{RayTable, SensorData, SonarRole, VehicleRig};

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
) -> Result<Vec<SensorData>, FieldError> {
    const WHAT: &str = "pass settings";
    positive(WHAT, "duration", settings.duration)?;
    finite(WHAT, "speed", settings.speed)?;
    let timing = Timing {
        span: (0.0, settings.duration),
        sonar_rate: positive(WHAT, "sonar_rate", settings.sonar_rate)?,
        camera_rate: non_negative(WHAT, "camera_rate", settings.camera_rate)?,
        pose_rate: positive(WHAT, "pose_rate", settings.pose_rate)?,
    };
    let sensing = SensorOptions {
        format: settings.format,
        noise: settings.noise,
        images: false,
    };
    render_messages(
        scene,
        rig,
        &timing,
        (&sensing, settings.seed),
        &|t| pass_pose(settings, t),
        &NavNoise::default(),
        &mut |_, _| {},
    )
}

/// How the sensors of a rendered pass are sampled.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorOptions {
    /// Ping layout.
    pub format: PingFormat,
    /// Ping noise.
    pub noise: SonarNoise,
    /// Whether camera frames carry their colour image (masks always come).
    pub images: bool,
}

/// Renders the pass a scene file describes: its trajectory, rates and navigation noise.
/// `progress(done, total)` is told after each sonar or camera exposure.
pub fn render_scene_pass(
    file: &SceneFile,
    sensing: &SensorOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<SensorData>, FieldError> {
    let v = &file.vehicle;
    let timing = Timing {
        span: v.span,
        sonar_rate: v.sonar_rate_hz,
        camera_rate: v.camera_rate_hz,
        pose_rate: v.pose_rate_hz,
    };
    let nav = NavNoise {
        position_m: v.pose_noise_m,
        heading_rad: v.heading_noise_rad,
        drift_m_per_s: v.drift_m_per_s,
    };
    let truth = |t: f64| v.trajectory.pose_at(t).expect("times lie within the waypoints");
    render_messages(
        &file.scene,
        &v.rig,
        &timing,
        (sensing, file.seed),
        &truth,
        &nav,
        progress,
    )
}

/// When each stream fires.
struct Timing {
    span: (f64, f64),
    sonar_rate: f64,
    camera_rate: f64,
    pose_rate: f64,
}

/// The errors of the vehicle's navigation: reported poses are the true ones plus drift
/// and white noise (sensors always see from the true pose).
#[derive(Default)]
struct NavNoise {
    position_m: f64,
    heading_rad: f64,
    drift_m_per_s: [f64; 3],
}

fn render_messages(
    scene: &Scene,
    rig: &VehicleRig,
    timing: &Timing,
    (sensing, seed): (&SensorOptions, u64),
    truth: &dyn Fn(f64) -> Transform,
    nav: &NavNoise,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<SensorData>, FieldError> {
    let mut rng = SeededRng::new(seed);
    // Navigation, detector and image noise have streams of their own, so none of them
    // changes the others' bytes.
    let mut nav_rng = SeededRng::new(seed ^ 0x6e61_7669_6761_7465);
    let mut detector_rng = SeededRng::new(seed ^ 0x6465_7465_6374_6f72);
    let mut image_rng = SeededRng::new(seed ^ 0x696d_6167_6573_0000);
    let (start, end) = timing.span;
    // Ticks from the start; poses also at the end itself, sensors only before it.
    let times = |rate: f64, offset: f64, through_end: bool| {
        let ticks = if rate > 0.0 {
            (end - start - offset) * rate
        } else {
            -1.0
        };
        let n = if ticks < 0.0 {
            0
        } else if through_end {
            ticks.floor() as i64 + 1
        } else {
            ticks.ceil() as i64
        };
        (0..n).map(move |k| start + offset + k as f64 / rate)
    };
    let camera_stamps: Vec<f64> = match rig.camera {
        Some(_) => times(timing.camera_rate, CAMERA_DELAY, false).collect(),
        None => Vec::new(),
    };
    let sonar_stamps: Vec<f64> = times(timing.sonar_rate, 0.0, false).collect();
    let total = sonar_stamps.len() + camera_stamps.len();
    let mut out = Vec::new();
    for stamp in times(timing.pose_rate, 0.0, true) {
        let t = truth(stamp);
        let drift = nalgebra::Vector3::from(nav.drift_m_per_s) * (stamp - start);
        let noise =
            nalgebra::Vector3::new(nav_rng.normal(), nav_rng.normal(), nav_rng.normal()) * nav.position_m;
        let yaw = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, nav.heading_rad * nav_rng.normal());
        let reported = Transform::from_parts((t.translation.vector + drift + noise).into(), yaw * t.rotation);
        out.push(SensorData::Pose {
            stamp,
            pose: reported,
        });
    }
    for (k, &stamp) in sonar_stamps.iter().enumerate() {
        for (role, delay) in [
            (SonarRole::Horizontal, 0.0),
            (SonarRole::Vertical, VERTICAL_PING_DELAY),
        ] {
            let ping = render_ping(
                scene,
                rig.sonar(role),
                &truth(stamp + delay),
                stamp + delay,
                sensing.format,
                sensing.noise,
                &mut rng,
            )?;
            out.push(SensorData::Ping { role, ping });
        }
        progress(k + 1, total);
    }
    if let Some(camera) = &rig.camera {
        let rays = RayTable::new(camera.model());
        let image_model = ImageModel::default();
        for (k, &stamp) in camera_stamps.iter().enumerate() {
            let (mask, image) = render_camera_frame(
                scene,
                camera,
                &rays,
                &truth(stamp),
                (&DetectorModel::default(), &mut detector_rng),
                sensing.images.then_some((&image_model, &mut image_rng)),
            );
            out.push(SensorData::Camera {
                stamp,
                mask: Some(mask),
                image,
            });
            progress(sonar_stamps.len() + k + 1, total);
        }
    }
    out.sort_by(|a, b| a.stamp().total_cmp(&b.stamp()));
    Ok(out)
}

/// The vertical sonar fires this long after the horizontal one, seconds.
const VERTICAL_PING_DELAY: f64 = 0.03;
/// Camera exposures are offset from the pings by this much, seconds.
const CAMERA_DELAY: f64 = 0.01;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_file_pass_is_deterministic_and_navigation_drifts_as_told() {
        // One ball, 2 s at 0.1 m/s, with navigation noise and drift.
        let text = crate::scene_file::ONE_BALL_SCENE
            .replace(
                "waypoints = [{ t = 0.0, xyz = [0, 0, 0] }, { t = 10.0, xyz = [1, 0, 0] }]",
                "waypoints = [{ t = 0.0, xyz = [0, 0, 0] }, { t = 2.0, xyz = [0, 0.2, 0] }]",
            )
            .replace(
                "rig = \"tank\"",
                "rig = \"tank\"\npose_noise_m = 0.01\ndrift_m_per_s = [0.02, 0.0, 0.0]\ncamera_rate_hz = 2.0",
            );
        let file = SceneFile::parse(&text, "t", std::path::Path::new(".")).unwrap();
        assert_eq!(file.vehicle.camera_rate_hz, 2.0);
        let format = PingFormat {
            beams: 128,
            ranges: 200,
            elevation_rays: 8,
        };
        let sensing = SensorOptions {
            format,
            ..SensorOptions::default()
        };
        let mut reported = Vec::new();
        let a = render_scene_pass(&file, &sensing, &mut |done, total| reported.push((done, total))).unwrap();
        assert_eq!(reported.len(), 24, "20 sonar ticks, 4 camera frames");
        assert_eq!(reported.last(), Some(&(24, 24)));
        let with_images = SensorOptions {
            images: true,
            ..sensing
        };
        let b = render_scene_pass(&file, &with_images, &mut |_, _| {}).unwrap();
        assert!(b.iter().all(|m| {
            match m {
                SensorData::Camera {
                    image: Some(i),
                    mask: Some(mask),
                    ..
                } => (i.width(), i.height()) == (mask.width(), mask.height()),
                SensorData::Camera { .. } => false,
                _ => true,
            }
        }));
        let pings = |m: &[SensorData]| {
            m.iter()
                .filter_map(|m| {
                    if let SensorData::Ping { ping, .. } = m {
                        Some(ping.clone())
                    } else {
                        None
                    }
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(pings(&a), pings(&b));
        assert_eq!(pings(&a).len(), 40, "10 Hz × 2 s × 2 sonars");
        assert_eq!(
            a.iter()
                .filter(|m| matches!(m, SensorData::Camera { .. }))
                .count(),
            4
        );
        // Reported x = true x (0) + 0.02 t + N(0, 0.01²).
        let poses: Vec<(f64, f64)> = a
            .iter()
            .filter_map(|m| {
                if let SensorData::Pose { stamp, pose } = m {
                    Some((*stamp, pose.translation.vector.x))
                } else {
                    None
                }
            })
            .collect();
        assert_eq!(poses.len(), 101);
        let residuals: Vec<f64> = poses.iter().map(|(t, x)| x - 0.02 * t).collect();
        let mean = residuals.iter().sum::<f64>() / residuals.len() as f64;
        let sd = (residuals.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / residuals.len() as f64).sqrt();
        assert!(
            mean.abs() < 0.004 && (sd - 0.01).abs() < 0.003,
            "mean {mean}, sd {sd}"
        );
    }
}
