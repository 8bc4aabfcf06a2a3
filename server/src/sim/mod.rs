//! A small scene renderer that turns known geometry into real sensor data: sonar pings
//! (the [`SonarPing`](crate::sensors::SonarPing) type, nothing precomputed) and camera label
//! images. Tests place targets analytically with it, the benchmarks and the offline demo
//! run on it. Scenes are posed spheres, cylinders, boxes, planes and triangle meshes; every random draw comes from a seeded
//! [`SimRng`], so the same scene and seed give the same bytes.

mod camera_render;
mod mesh;
mod pass;
mod rng;
mod scene;
mod scene_file;
mod shapes;
mod sonar_render;

pub use camera_render::{
    DetectorModel, ImageModel, render_camera_frame, render_detections, render_image, render_mask,
};
pub use mesh::{MeshError, TriangleMesh};
pub use pass::{PassSettings, SensorOptions, SimMessage, pass_pose, render_pass, render_scene_pass};
pub use rng::SimRng;
pub use scene::{Hit, RayCaster, Scene, SceneObject, Water};
#[cfg(test)]
pub(crate) use scene_file::ONE_BALL_SCENE;
pub use scene_file::{SceneFile, SceneFileError, VehicleSpec, scene_by_name_or_path, shipped_scene};
pub use shapes::Shape;
pub use sonar_render::{PingFormat, SonarNoise, render_ping};

/// The paper's tank rig, as shipped in `deploy/rigs/tank.toml`.
pub const TANK_RIG: &str = include_str!("../../../deploy/rigs/tank.toml");

/// [`TANK_RIG`], read.
pub fn tank_rig() -> crate::sensors::VehicleRig {
    crate::sensors::VehicleRig::parse_toml(TANK_RIG, "deploy/rigs/tank.toml")
        .expect("the shipped rig is valid (tested)")
}
