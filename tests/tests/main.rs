//! seamap's end-to-end tests, linked as one binary: every file beside this one is a module
//! here rather than a test binary of its own, so that the suite links once (each binary
//! carries the whole server) and its build stays small on disk.

mod auth;
mod cli_service;
mod corrections;
mod crate_dependencies;
mod deploy;
mod docs;
mod durability;
mod error_paths;
mod export;
mod fidelity;
mod foxglove;
mod fusion;
mod keyframes;
mod limits;
mod occupancy_grid;
mod planner_queries;
mod push_channel;
mod ros2_bag;
mod ros2_fixtures;
mod ros2_router;
mod segmentation;
mod segmentation_service;
mod service;
mod session;
mod shutdown;
mod tls;
mod transports_agree;
mod viewer;
mod zenoh_access;
