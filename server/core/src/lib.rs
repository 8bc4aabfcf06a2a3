//! seamap's method, as a library with no network: validated sensor data in, fused point
//! clouds and a Gaussian-process occupancy map with uncertainty out.
//!
//! Data flows one way: [`sensors`] (validated pings, camera frames, masks, the rig) →
//! [`vehicle`] (time synchronisation, poses at ping time, keyframes) → [`fusion`] (CFAR,
//! stereo matching, the camera's regions, confidence: a [`fusion::FusedCloud`] per keyframe)
//! → [`mapping`] (GPC, GP and log-odds maps; point, box and ray queries) → [`formats`]
//! (OctoMap `.bt`, PLY, PCD, snapshots, KFC1 keyframes). [`Method`] names the paper's five
//! methods, [`preset`] its parameter sets and rig, [`session_data`] a session's configuration
//! and reports as plain data.
//!
//! What it may depend on: numeric and file-format crates (nalgebra, rayon, png, a JPEG
//! decoder, serde and toml for rig files). Never tokio, tonic, axum, hyper, zenoh, ort or
//! prost — a test in the workspace's test command checks the dependency tree — so it builds
//! for a vehicle's own computer, where an integration maps as it drives:
//!
//! ```
//! use std::sync::Arc;
//! use seamap_core::fusion::{Fuser, FusionParams};
//! use seamap_core::geometry::Point;
//! use seamap_core::mapping::{GpParams, GpcMap, OccupancyMap, occupancy_at};
//! use seamap_core::preset::tank_rig;
//! use seamap_core::vehicle::VehiclePipeline;
//!
//! // The vehicle's drivers stand in here: two seconds of the simulated tank pass.
//! let mut scene = seamap_sim::shipped_scene("tank_single_disk").unwrap();
//! scene.vehicle.span.1 = scene.vehicle.span.0 + 2.0;
//! let items = seamap_sim::render_scene_pass(&scene, &Default::default(), &mut |_, _| {}).unwrap();
//!
//! let fuser = Fuser::new(tank_rig(), FusionParams::tank()).unwrap();
//! let mut pipeline = VehiclePipeline::new(Arc::new(fuser));
//! let mut map = GpcMap::new(GpParams::tank()).unwrap();
//! for item in items {
//!     for input in pipeline.push(item).unwrap() {
//!         map.insert(&input.scan()).unwrap();
//!     }
//! }
//! for input in pipeline.finish() {
//!     map.insert(&input.scan()).unwrap();
//! }
//! assert!(map.version() > 0, "keyframes were mapped");
//! let [ahead] = occupancy_at(&map, &[Point::new(1.0, 0.0, 0.0)]).unwrap().try_into().unwrap();
//! println!("1 m ahead: p = {:.2}, {:?}", ahead.probability, ahead.state);
//! ```

pub mod correction;
pub mod error;
pub mod formats;
pub mod fusion;
pub mod geometry;
pub mod mapping;
mod method;
pub mod preset;
pub mod rng;
pub mod sensors;
pub mod session_data;
pub mod vehicle;

pub use error::FieldError;
pub use method::Method;
