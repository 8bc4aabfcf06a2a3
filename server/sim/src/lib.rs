//! seamap's simulator and the paper's evaluation, on `seamap-core`.
//!
//! The simulator turns known geometry into real sensor data: sonar pings (the core's
//! [`SonarPing`](seamap_core::sensors::SonarPing), nothing precomputed), camera label images
//! and colour images, and a vehicle's poses, as the time-ordered
//! [`SensorData`](seamap_core::sensors::SensorData) items a vehicle streams. Scenes are posed
//! spheres, cylinders, boxes, planes and triangle meshes, built in code or read from TOML
//! scene files (`docs/scenes.md`); every random draw comes from a seeded
//! [`SeededRng`](seamap_core::rng::SeededRng), so the same scene and seed give the same bytes.
//! [`eval`] runs the paper's five methods on a scene's streams and scores each map against
//! the scene's true surfaces. Tests, benchmarks, the client's `demo`, `sim` and `eval` and
//! the server's `--demo` run on it.
//!
//! Depends on `seamap-core` only (no network, no ONNX Runtime).
//!
//! ```
//! use seamap_sim::{SensorOptions, render_scene_pass, shipped_scene};
//! use seamap_core::sensors::SensorData;
//!
//! let scene = shipped_scene("tank_single_disk").unwrap();
//! let mut short = scene.clone();
//! short.vehicle.span.1 = short.vehicle.span.0 + 0.5; // half a second of the pass
//! let items = render_scene_pass(&short, &SensorOptions::default(), &mut |_, _| {}).unwrap();
//! assert!(items.iter().any(|item| matches!(item, SensorData::Ping { .. })));
//! assert!(items.windows(2).all(|w| w[0].stamp() <= w[1].stamp()));
//! ```

pub mod eval;

mod camera_render;
mod mesh;
mod pass;
mod scene;
mod scene_file;
mod shapes;
mod sonar_render;
mod surface_samples;

pub use camera_render::{
    DetectorModel, ImageModel, render_camera_frame, render_detections, render_image, render_mask,
};
pub use mesh::{MeshError, TriangleMesh};
pub use pass::{PassRender, PassSettings, SensorOptions, pass_pose, render_pass, render_scene_pass};
pub use scene::{Hit, RayCaster, Scene, SceneObject, Water};
pub use scene_file::{
    ONE_BALL_SCENE, SHIPPED_SCENES, SceneFile, SceneFileError, VehicleSpec, scene_by_name_or_path,
    shipped_scene,
};
pub use shapes::Shape;
pub use sonar_render::{PingFormat, SonarNoise, render_ping};
pub use surface_samples::SurfaceSample;
