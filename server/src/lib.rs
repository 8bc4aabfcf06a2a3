//! seamap's core: opti-acoustic fusion for underwater vehicles, as a library the service
//! wraps.
//!
//! Data flows one way: [`sensors`] (validated pings, masks, the rig) → [`session`]
//! (time synchronisation, poses, keyframes) → [`fusion`] (CFAR, stereo matching, the
//! camera's regions, confidence) → a [`fusion::FusedCloud`] per keyframe, for the mapper.
//! [`sim`] renders simple scenes into real pings and masks for tests, benchmarks and the
//! offline demo, [`eval`] scores the paper's five methods on them, [`formats`] reads and
//! writes files, and [`wire`] is the one place where the protobuf schema meets the domain
//! types. Nothing here does network I/O.
//!
//! ```
//! use seamap::sensors::VehicleRig;
//! use seamap::fusion::{Fuser, FusionParams};
//!
//! let rig = VehicleRig::parse_toml(seamap::sim::TANK_RIG, "tank.toml").unwrap();
//! let fuser = Fuser::new(rig, FusionParams::tank()).unwrap();
//! assert_eq!(fuser.rig().name, "tank");
//! ```

pub mod api;
pub mod error;
pub mod eval;
pub mod formats;
pub mod fusion;
pub mod geometry;
pub mod mapping;
pub mod preset;
pub mod segmentation;
pub mod sensors;
pub mod session;
pub mod sim;
pub mod wire;

pub use error::FieldError;
