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
    let settings = *settings;
    let pass = PassRender::new(
        scene.clone(),
        rig.clone(),
        &timing,
        (&sensing, settings.seed),
        Box::new(move |t| pass_pose(&settings, t)),
        NavNoise::default(),
    );
    collect(pass, &mut |_, _| {})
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
    collect(PassRender::of_scene_file(file, sensing), progress)
}

fn collect(
    mut pass: PassRender,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<SensorData>, FieldError> {
    let mut out = Vec::new();
    let mut reported = 0;
    while let Some(item) = pass.next() {
        out.push(item?);
        let (done, total) = pass.progress();
        if done > reported {
            reported = done;
            progress(done, total);
        }
    }
    Ok(out)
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
#[derive(Debug, Default)]
struct NavNoise {
    position_m: f64,
    heading_rad: f64,
    drift_m_per_s: [f64; 3],
}

/// A pass rendered item by item in time order, each stream drawing from its own seeded
/// generator in its own order: collecting it gives exactly the bytes of rendering every
/// stream at once and sorting by time, and a live feed (the server's `--demo`) can
/// stream items while the rest are still to be rendered.
pub struct PassRender {
    scene: Scene,
    rig: VehicleRig,
    sensing: SensorOptions,
    truth: Box<dyn Fn(f64) -> Transform + Send>,
    nav: NavNoise,
    start: f64,
    pose_stamps: Vec<f64>,
    sonar_stamps: Vec<f64>,
    camera_stamps: Vec<f64>,
    /// Next unrendered item of each stream.
    next: [usize; 3],
    sonar_rng: SeededRng,
    nav_rng: SeededRng,
    detector_rng: SeededRng,
    image_rng: SeededRng,
    rays: Option<RayTable>,
    /// Rendered items not yet handed out, with their order key.
    ready: Vec<(OrderKey, SensorData)>,
    failed: bool,
}

impl std::fmt::Debug for PassRender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PassRender")
            .field("progress", &self.progress())
            .finish_non_exhaustive()
    }
}

/// Where an item goes in the pass: by time, then poses before pings before camera
/// frames, then each stream's own order (what a stable sort by time of the streams
/// rendered one after the other gives).
#[derive(Debug, Clone, Copy, PartialEq)]
struct OrderKey {
    stamp: f64,
    stream: usize,
    index: usize,
}

impl OrderKey {
    fn order(&self, other: &OrderKey) -> std::cmp::Ordering {
        (self.stamp.total_cmp(&other.stamp))
            .then(self.stream.cmp(&other.stream))
            .then(self.index.cmp(&other.index))
    }
}

const POSES: usize = 0;
const SONARS: usize = 1;
const CAMERA: usize = 2;

impl PassRender {
    /// The pass a scene file describes, with its own seed ([`render_scene_pass`], one
    /// item at a time).
    pub fn of_scene_file(file: &SceneFile, sensing: &SensorOptions) -> Self {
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
        let trajectory = v.trajectory.clone();
        Self::new(
            file.scene.clone(),
            v.rig.clone(),
            &timing,
            (sensing, file.seed),
            Box::new(move |t| trajectory.pose_at(t).expect("times lie within the waypoints")),
            nav,
        )
    }

    fn new(
        scene: Scene,
        rig: VehicleRig,
        timing: &Timing,
        (sensing, seed): (&SensorOptions, u64),
        truth: Box<dyn Fn(f64) -> Transform + Send>,
        nav: NavNoise,
    ) -> Self {
        let (start, end) = timing.span;
        // Ticks from the start; poses also at the end itself, sensors only before it.
        let times = |rate: f64, offset: f64, through_end: bool| -> Vec<f64> {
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
            (0..n).map(move |k| start + offset + k as f64 / rate).collect()
        };
        let camera_stamps = match rig.camera {
            Some(_) => times(timing.camera_rate, CAMERA_DELAY, false),
            None => Vec::new(),
        };
        let rays = rig.camera.as_ref().map(|c| RayTable::new(c.model()));
        Self {
            pose_stamps: times(timing.pose_rate, 0.0, true),
            sonar_stamps: times(timing.sonar_rate, 0.0, false),
            camera_stamps,
            next: [0; 3],
            // Navigation, detector and image noise have streams of their own, so none of
            // them changes the others' bytes.
            sonar_rng: SeededRng::new(seed),
            nav_rng: SeededRng::new(seed ^ 0x6e61_7669_6761_7465),
            detector_rng: SeededRng::new(seed ^ 0x6465_7465_6374_6f72),
            image_rng: SeededRng::new(seed ^ 0x696d_6167_6573_0000),
            rays,
            scene,
            rig,
            sensing: *sensing,
            truth,
            nav,
            start,
            ready: Vec::new(),
            failed: false,
        }
    }

    /// Sonar ticks and camera exposures rendered so far, and in all.
    pub fn progress(&self) -> (usize, usize) {
        (
            self.next[SONARS] + self.next[CAMERA],
            self.sonar_stamps.len() + self.camera_stamps.len(),
        )
    }

    /// The key of each stream's next unrendered item.
    fn upcoming(&self, stream: usize) -> Option<OrderKey> {
        let (stamps, index) = match stream {
            POSES => (&self.pose_stamps, self.next[POSES]),
            // A tick's horizontal ping comes first; its vertical one follows.
            SONARS => (&self.sonar_stamps, 2 * self.next[SONARS]),
            _ => (&self.camera_stamps, self.next[CAMERA]),
        };
        let k = self.next[stream];
        stamps.get(k).map(|&stamp| OrderKey { stamp, stream, index })
    }

    /// Renders the next item (or pair of pings) of a stream into `ready`.
    fn render(&mut self, stream: usize) -> Result<(), FieldError> {
        let k = self.next[stream];
        self.next[stream] += 1;
        match stream {
            POSES => {
                let stamp = self.pose_stamps[k];
                let t = (self.truth)(stamp);
                let nav = &self.nav;
                let rng = &mut self.nav_rng;
                let drift = nalgebra::Vector3::from(nav.drift_m_per_s) * (stamp - self.start);
                let noise = nalgebra::Vector3::new(rng.normal(), rng.normal(), rng.normal()) * nav.position_m;
                let yaw =
                    nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, nav.heading_rad * rng.normal());
                let pose =
                    Transform::from_parts((t.translation.vector + drift + noise).into(), yaw * t.rotation);
                let key = OrderKey {
                    stamp,
                    stream,
                    index: k,
                };
                self.ready.push((key, SensorData::Pose { stamp, pose }));
            }
            SONARS => {
                let tick = self.sonar_stamps[k];
                for (i, (role, delay)) in [
                    (SonarRole::Horizontal, 0.0),
                    (SonarRole::Vertical, VERTICAL_PING_DELAY),
                ]
                .into_iter()
                .enumerate()
                {
                    let stamp = tick + delay;
                    let ping = render_ping(
                        &self.scene,
                        self.rig.sonar(role),
                        &(self.truth)(stamp),
                        stamp,
                        self.sensing.format,
                        self.sensing.noise,
                        &mut self.sonar_rng,
                    )?;
                    let key = OrderKey {
                        stamp,
                        stream,
                        index: 2 * k + i,
                    };
                    self.ready.push((key, SensorData::Ping { role, ping }));
                }
            }
            _ => {
                let stamp = self.camera_stamps[k];
                let camera = self
                    .rig
                    .camera
                    .as_ref()
                    .expect("camera stamps only with a camera");
                let rays = self.rays.as_ref().expect("a ray table with the camera");
                let (mask, image) = render_camera_frame(
                    &self.scene,
                    camera,
                    rays,
                    &(self.truth)(stamp),
                    (&DetectorModel::default(), &mut self.detector_rng),
                    self.sensing
                        .images
                        .then_some((&ImageModel::default(), &mut self.image_rng)),
                );
                let key = OrderKey {
                    stamp,
                    stream,
                    index: k,
                };
                self.ready.push((
                    key,
                    SensorData::Camera {
                        stamp,
                        mask: Some(mask),
                        image,
                    },
                ));
            }
        }
        Ok(())
    }
}

impl Iterator for PassRender {
    type Item = Result<SensorData, FieldError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        loop {
            let upcoming = [POSES, SONARS, CAMERA]
                .into_iter()
                .filter_map(|s| self.upcoming(s))
                .min_by(OrderKey::order);
            let earliest_ready =
                (0..self.ready.len()).min_by(|&a, &b| self.ready[a].0.order(&self.ready[b].0));
            if let Some(i) = earliest_ready
                && upcoming.is_none_or(|next| self.ready[i].0.order(&next).is_lt())
            {
                return Some(Ok(self.ready.swap_remove(i).1));
            }
            if let Err(error) = self.render(upcoming?.stream) {
                self.failed = true;
                return Some(Err(error));
            }
        }
    }
}

/// The vertical sonar fires this long after the horizontal one, seconds.
const VERTICAL_PING_DELAY: f64 = 0.03;
/// Camera exposures are offset from the pings by this much, seconds.
const CAMERA_DELAY: f64 = 0.01;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn items_come_in_time_order_even_when_pings_overtake_each_other() {
        // At 40 Hz the vertical ping (30 ms after its horizontal one) comes after the next
        // horizontal ping; poses at 40 Hz share the horizontal pings' stamps.
        let settings = PassSettings {
            duration: 0.5,
            sonar_rate: 40.0,
            pose_rate: 40.0,
            camera_rate: 5.0,
            format: PingFormat {
                beams: 32,
                ranges: 50,
                elevation_rays: 2,
            },
            ..PassSettings::default()
        };
        let rig = seamap_core::preset::tank_rig();
        let items = render_pass(&Scene::demo(), &rig, &settings).unwrap();
        assert_eq!(items.len(), 21 + 2 * 20 + 3);
        for pair in items.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            assert!(a.stamp() <= b.stamp(), "{} then {}", a.stamp(), b.stamp());
            if a.stamp() == b.stamp() {
                assert!(matches!(a, SensorData::Pose { .. }), "poses first at one stamp");
            }
        }
        let roles: Vec<_> = items
            .iter()
            .filter_map(|i| match i {
                SensorData::Ping { role, .. } => Some(*role),
                _ => None,
            })
            .take(4)
            .collect();
        use SonarRole::{Horizontal as H, Vertical as V};
        assert_eq!(roles, [H, H, V, H], "V(0) at 30 ms comes after H(1) at 25 ms");
    }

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
