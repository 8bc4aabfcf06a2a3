//! Scene files (TOML; `docs/scenes.md` documents every key): the objects and water of a
//! scene, the vehicle that passes them, and the seed of every random draw.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Deserialize;

use crate::{Scene, SceneObject, Shape, TriangleMesh, Water};
use seamap_core::error::{FieldError, finite, non_negative, positive};
use seamap_core::geometry::{Point, Transform, transform_from_xyz_rpy};
use seamap_core::sensors::VehicleRig;
use seamap_core::vehicle::PoseTrack;

/// Why a scene file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SceneFileError {
    /// A file could not be read.
    #[error("scene {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Not valid TOML, or a key unknown, missing or of the wrong type.
    #[error("scene {origin}: {source}")]
    Syntax {
        /// The file.
        origin: String,
        /// The parser's message, with line and key.
        source: Box<toml::de::Error>,
    },
    /// A value is out of range, a mesh or rig does not load.
    #[error("scene {origin}: {reason}")]
    Invalid {
        /// The file.
        origin: String,
        /// The field and what is wrong.
        reason: String,
    },
}

/// How the vehicle moves and senses.
#[derive(Debug, Clone)]
pub struct VehicleSpec {
    /// Its sensors.
    pub rig: VehicleRig,
    /// The rig file the sensors were read from (TOML), for recordings.
    pub rig_toml: String,
    /// Timed waypoints `T_map_vehicle`, interpolated linearly (slerp for rotation).
    pub trajectory: PoseTrack,
    /// First and last waypoint times, seconds.
    pub span: (f64, f64),
    /// Sonar ping rate, Hz.
    pub sonar_rate_hz: f64,
    /// Camera rate, Hz (0: no camera frames).
    pub camera_rate_hz: f64,
    /// Pose rate, Hz.
    pub pose_rate_hz: f64,
    /// White noise on reported positions, metres (σ).
    pub pose_noise_m: f64,
    /// White noise on reported headings, radians (σ).
    pub heading_noise_rad: f64,
    /// Drift of reported positions, metres per second along x, y, z.
    pub drift_m_per_s: [f64; 3],
}

/// A scene file, read.
#[derive(Debug, Clone)]
pub struct SceneFile {
    /// Its name.
    pub name: String,
    /// Seed of every random draw.
    pub seed: u64,
    /// Objects and water.
    pub scene: Scene,
    /// The vehicle.
    pub vehicle: VehicleSpec,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneToml {
    name: String,
    seed: u64,
    #[serde(default)]
    water: Option<WaterToml>,
    scored_box: Option<BoxToml>,
    vehicle: VehicleToml,
    objects: Vec<ObjectToml>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxToml {
    min: [f64; 3],
    max: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WaterToml {
    attenuation_per_m: f64,
    backscattering_per_m: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VehicleToml {
    rig: String,
    #[serde(default = "ten")]
    sonar_rate_hz: f64,
    #[serde(default = "five")]
    camera_rate_hz: f64,
    #[serde(default = "fifty")]
    pose_rate_hz: f64,
    #[serde(default)]
    pose_noise_m: f64,
    #[serde(default)]
    heading_noise_deg: f64,
    #[serde(default)]
    drift_m_per_s: [f64; 3],
    waypoints: Vec<WaypointToml>,
}

fn ten() -> f64 {
    10.0
}
fn five() -> f64 {
    5.0
}
fn fifty() -> f64 {
    50.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WaypointToml {
    t: f64,
    xyz: [f64; 3],
    #[serde(default)]
    rpy_deg: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectToml {
    name: String,
    /// sphere | cylinder | box | plane | mesh; the keys below that apply to it.
    shape: String,
    radius: Option<f64>,
    length: Option<f64>,
    size: Option<[f64; 3]>,
    file: Option<String>,
    scale: Option<f64>,
    #[serde(default)]
    xyz: [f64; 3],
    #[serde(default)]
    rpy_deg: [f64; 3],
    reflectivity: f64,
    albedo: f64,
    colour: Option<[f64; 3]>,
    #[serde(default)]
    label: u16,
    ground_truth: bool,
}

/// The shipped rigs, by name.
fn shipped_rig(name: &str) -> Option<&'static str> {
    match name {
        "tank" => Some(include_str!("../../../deploy/rigs/tank.toml")),
        "marina" => Some(include_str!("../../../deploy/rigs/marina.toml")),
        _ => None,
    }
}

impl SceneFile {
    /// The parameter preset for the scene's vehicle: "marina" for the marina rig, else "tank".
    pub fn preset(&self) -> &'static str {
        match self.vehicle.rig.name.as_str() {
            "marina" => "marina",
            _ => "tank",
        }
    }

    /// Reads a scene file; meshes and rig files are found relative to it.
    pub fn from_file(path: &Path) -> Result<Self, SceneFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneFileError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(
            &text,
            &path.display().to_string(),
            path.parent().unwrap_or(Path::new(".")),
        )
    }

    /// Reads scene TOML; `origin` names it in errors, `dir` resolves relative paths.
    pub fn parse(text: &str, origin: &str, dir: &Path) -> Result<Self, SceneFileError> {
        let raw: SceneToml = toml::from_str(text).map_err(|e| SceneFileError::Syntax {
            origin: origin.into(),
            source: Box::new(e),
        })?;
        let invalid = |reason: String| SceneFileError::Invalid {
            origin: origin.into(),
            reason,
        };
        let field = |e: FieldError| invalid(e.to_string());
        let water = match raw.water {
            Some(w) => {
                let water = Water {
                    attenuation_per_m: non_negative("water", "attenuation_per_m", w.attenuation_per_m)
                        .map_err(field)?,
                    backscattering_per_m: non_negative(
                        "water",
                        "backscattering_per_m",
                        w.backscattering_per_m,
                    )
                    .map_err(field)?,
                };
                if water.backscattering_per_m > water.attenuation_per_m {
                    return Err(invalid(format!(
                        "water: backscattering_per_m ({}) exceeds attenuation_per_m ({}): backscattering is part \
                         of the attenuation",
                        water.backscattering_per_m, water.attenuation_per_m
                    )));
                }
                water
            }
            None => Water::default(),
        };
        let scored_box = match raw.scored_box {
            Some(b) => {
                for (k, v) in b.min.iter().chain(&b.max).enumerate() {
                    finite("scored_box", if k < 3 { "min" } else { "max" }, *v).map_err(field)?;
                }
                if (0..3).any(|a| b.min[a] >= b.max[a]) {
                    return Err(invalid(format!(
                        "scored_box: `min` {:?} must be below `max` {:?} on every axis",
                        b.min, b.max
                    )));
                }
                Some((Point::from(b.min), Point::from(b.max)))
            }
            None => None,
        };
        if raw.objects.is_empty() {
            return Err(invalid(
                "`objects` is empty: a scene needs at least one object".into(),
            ));
        }
        let mut objects = Vec::with_capacity(raw.objects.len());
        for (i, o) in raw.objects.into_iter().enumerate() {
            objects.push(
                o.into_object(dir)
                    .map_err(|reason| invalid(format!("objects[{i}]: {reason}")))?,
            );
        }
        let vehicle = raw
            .vehicle
            .into_spec(dir)
            .map_err(|reason| invalid(format!("vehicle: {reason}")))?;
        Ok(Self {
            name: raw.name,
            seed: raw.seed,
            scene: Scene {
                objects,
                water,
                scored_box,
            },
            vehicle,
        })
    }
}

fn pose(what: &'static str, xyz: [f64; 3], rpy_deg: [f64; 3]) -> Result<Transform, FieldError> {
    for (k, v) in xyz.iter().chain(&rpy_deg).enumerate() {
        finite(what, if k < 3 { "xyz" } else { "rpy_deg" }, *v)?;
    }
    Ok(transform_from_xyz_rpy(xyz, rpy_deg.map(f64::to_radians)))
}

impl ObjectToml {
    fn into_object(self, dir: &Path) -> Result<SceneObject, String> {
        const WHAT: &str = "object";
        let e = |e: FieldError| e.to_string();
        let unit = |field: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(format!("`{field}` must be in [0, 1], got {v}"))
            }
        };
        // Each shape takes exactly its own keys.
        let given = [
            ("radius", self.radius.is_some()),
            ("length", self.length.is_some()),
            ("size", self.size.is_some()),
            ("file", self.file.is_some()),
            ("scale", self.scale.is_some()),
        ];
        let takes: &[&str] = match self.shape.as_str() {
            "sphere" => &["radius"],
            "cylinder" => &["radius", "length"],
            "box" => &["size"],
            "plane" => &[],
            "mesh" => &["file", "scale"],
            other => {
                return Err(format!(
                    "`shape` must be sphere, cylinder, box, plane or mesh, got {other:?}"
                ));
            }
        };
        if let Some((key, _)) = given.iter().find(|(key, set)| *set && !takes.contains(key)) {
            return Err(format!("`{key}` does not apply to a {}", self.shape));
        }
        let need = |key: &str, v: Option<f64>| {
            v.ok_or_else(|| format!("a {} needs `{key}`", self.shape))
                .and_then(|v| positive(WHAT, key, v).map_err(e))
        };
        let shape = match self.shape.as_str() {
            "sphere" => Shape::Sphere {
                radius: need("radius", self.radius)?,
            },
            "cylinder" => Shape::Cylinder {
                radius: need("radius", self.radius)?,
                length: need("length", self.length)?,
            },
            "box" => {
                let size = self.size.ok_or("a box needs `size`")?;
                for v in size {
                    positive(WHAT, "size", v).map_err(e)?;
                }
                Shape::Cuboid { size }
            }
            "plane" => Shape::Plane,
            _ => {
                let file = self.file.as_deref().ok_or("a mesh needs `file`")?;
                let scale = positive(WHAT, "scale", self.scale.unwrap_or(1.0)).map_err(e)?;
                let mesh = TriangleMesh::from_file(&dir.join(file)).map_err(|err| err.to_string())?;
                Shape::Mesh(Arc::new(if scale == 1.0 { mesh } else { mesh.scaled(scale) }))
            }
        };
        Ok(SceneObject {
            name: self.name,
            shape,
            pose: pose(WHAT, self.xyz, self.rpy_deg).map_err(e)?,
            reflectivity: unit("reflectivity", self.reflectivity)?,
            albedo: unit("albedo", self.albedo)?,
            colour: match self.colour {
                Some([r, g, b]) => [unit("colour", r)?, unit("colour", g)?, unit("colour", b)?],
                None => [1.0; 3],
            },
            label: self.label,
            ground_truth: self.ground_truth,
        })
    }
}

impl VehicleToml {
    fn into_spec(self, dir: &Path) -> Result<VehicleSpec, String> {
        const WHAT: &str = "vehicle";
        let e = |e: FieldError| e.to_string();
        let rig_toml = match shipped_rig(&self.rig) {
            Some(text) => text.to_owned(),
            None => {
                let path = dir.join(&self.rig);
                std::fs::read_to_string(&path)
                    .map_err(|err| format!("reading rig {}: {err}", path.display()))?
            }
        };
        let rig = VehicleRig::parse_toml(&rig_toml, &self.rig).map_err(|err| err.to_string())?;
        if self.waypoints.len() < 2 {
            return Err("`waypoints` needs at least two entries".into());
        }
        // Waypoints may be far apart in time: any time between the first and the last is
        // interpolated.
        let mut trajectory = PoseTrack::new(f64::MAX).expect("positive");
        for (i, w) in self.waypoints.iter().enumerate() {
            finite(WHAT, &format!("waypoints[{i}].t"), w.t).map_err(e)?;
            trajectory
                .push(w.t, pose(WHAT, w.xyz, w.rpy_deg).map_err(e)?)
                .map_err(|err| format!("waypoints[{i}]: {err}"))?;
        }
        let span = (self.waypoints[0].t, self.waypoints[self.waypoints.len() - 1].t);
        Ok(VehicleSpec {
            rig,
            rig_toml,
            trajectory,
            span,
            sonar_rate_hz: positive(WHAT, "sonar_rate_hz", self.sonar_rate_hz).map_err(e)?,
            camera_rate_hz: non_negative(WHAT, "camera_rate_hz", self.camera_rate_hz).map_err(e)?,
            pose_rate_hz: positive(WHAT, "pose_rate_hz", self.pose_rate_hz).map_err(e)?,
            pose_noise_m: non_negative(WHAT, "pose_noise_m", self.pose_noise_m).map_err(e)?,
            heading_noise_rad: non_negative(WHAT, "heading_noise_deg", self.heading_noise_deg)
                .map_err(e)?
                .to_radians(),
            drift_m_per_s: {
                for v in self.drift_m_per_s {
                    finite(WHAT, "drift_m_per_s", v).map_err(e)?;
                }
                self.drift_m_per_s
            },
        })
    }
}

/// The scenes shipped in `deploy/scenes/`, by name: the paper's three environments, the
/// marina in murkier water, and `pier_bent`, a frame of members at one range
/// (docs/scenes.md).
pub const SHIPPED_SCENES: [&str; 5] = [
    "tank_single_disk",
    "tank_double_disk",
    "marina_pier",
    "marina_pier_murky",
    "pier_bent",
];

/// A scene shipped in `deploy/scenes/` (one of [`SHIPPED_SCENES`]), by name.
pub fn shipped_scene(name: &str) -> Result<SceneFile, SceneFileError> {
    let text = match name {
        "tank_single_disk" => include_str!("../../../deploy/scenes/tank_single_disk.toml"),
        "tank_double_disk" => include_str!("../../../deploy/scenes/tank_double_disk.toml"),
        "marina_pier" => include_str!("../../../deploy/scenes/marina_pier.toml"),
        "marina_pier_murky" => include_str!("../../../deploy/scenes/marina_pier_murky.toml"),
        "pier_bent" => include_str!("../../../deploy/scenes/pier_bent.toml"),
        other => {
            return Err(SceneFileError::Invalid {
                origin: other.into(),
                reason: format!("no such shipped scene ({})", SHIPPED_SCENES.join(", ")),
            });
        }
    };
    SceneFile::parse(text, name, Path::new("deploy/scenes"))
}

/// A scene named on a command line: a scene file's path if one exists there, else a
/// shipped scene's name.
pub fn scene_by_name_or_path(arg: &str) -> Result<SceneFile, SceneFileError> {
    let path = Path::new(arg);
    if path.is_file() {
        SceneFile::from_file(path)
    } else {
        shipped_scene(arg)
    }
}

/// A scene of one ball and a 10 s straight pass, small enough for tests.
pub const ONE_BALL_SCENE: &str = r#"
name = "t"
seed = 3
[vehicle]
rig = "tank"
waypoints = [{ t = 0.0, xyz = [0, 0, 0] }, { t = 10.0, xyz = [1, 0, 0] }]
[[objects]]
name = "ball"
shape = "sphere"
radius = 0.2
xyz = [2, 0, 0]
reflectivity = 0.9
albedo = 0.5
label = 1
ground_truth = true
"#;

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::geometry::Point;

    #[test]
    fn the_shipped_scenes_read() {
        for name in SHIPPED_SCENES {
            let s = shipped_scene(name).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s.name, name);
            assert!(s.scene.objects.iter().any(|o| o.ground_truth));
            assert!(
                s.vehicle.span.1 - s.vehicle.span.0 >= 30.0,
                "{name}: a pass of at least 30 s"
            );
            // The nearest target stands inside the sonars' range window from the start.
            let sonar = &s.vehicle.rig.horizontal;
            let start = s.vehicle.trajectory.pose_at(s.vehicle.span.0).unwrap();
            let near = s
                .scene
                .distance_to_surface(&Point::from(start.translation.vector));
            assert!(
                (sonar.min_range()..sonar.max_range()).contains(&near),
                "{name}: {near} m"
            );
        }
        assert!(shipped_scene("lake").is_err());
    }

    #[test]
    fn a_minimal_scene_reads_and_errors_name_the_field() {
        let s = SceneFile::parse(ONE_BALL_SCENE, "t", Path::new(".")).unwrap();
        assert_eq!(
            (s.seed, s.vehicle.sonar_rate_hz, s.vehicle.camera_rate_hz),
            (3, 10.0, 5.0)
        );
        let mid = s.vehicle.trajectory.pose_at(5.0).unwrap();
        assert!((mid.translation.vector.x - 0.5).abs() < 1e-12);
        let bad = |from: &str, to: &str| {
            SceneFile::parse(&ONE_BALL_SCENE.replace(from, to), "t", Path::new("."))
                .unwrap_err()
                .to_string()
        };
        assert!(
            bad("radius = 0.2", "radius = -0.2").contains("objects[0]")
                && bad("radius = 0.2", "radius = -0.2").contains("radius")
        );
        assert!(bad("reflectivity = 0.9", "reflectivity = 1.5").contains("reflectivity"));
        assert!(bad("shape = \"sphere\"", "shape = \"torus\"").contains("torus"));
        assert!(
            bad("radius = 0.2", "radius = 0.2\nlength = 1.0").contains("`length` does not apply to a sphere")
        );
        assert!(bad("radius = 0.2", "size = [1, 1, 1]").contains("`size` does not apply"));
        assert!(bad("rig = \"tank\"", "rig = \"missing.toml\"").contains("missing.toml"));
        assert!(
            bad("{ t = 10.0, xyz = [1, 0, 0] }", "{ t = 0.0, xyz = [1, 0, 0] }").contains("waypoints[1]")
        );
        assert!(bad("seed = 3", "seed = 3\ncolour = 1").contains("colour"));
        let water = |text: &str| bad("[vehicle]", &format!("[water]\n{text}\n[vehicle]"));
        assert!(
            water("attenuation_per_m = 0.5\nbackscattering_per_m = 0.6")
                .contains("backscattering_per_m (0.6) exceeds attenuation_per_m (0.5)")
        );
        assert!(water("attenuation_per_m = 0.5\nbackscatter = 0.1").contains("backscatter"));
        let mesh_missing = ONE_BALL_SCENE.replace(
            "shape = \"sphere\"\nradius = 0.2",
            "shape = \"mesh\"\nfile = \"nowhere.stl\"",
        );
        assert!(
            SceneFile::parse(&mesh_missing, "t", Path::new("."))
                .unwrap_err()
                .to_string()
                .contains("nowhere.stl")
        );
    }
}
