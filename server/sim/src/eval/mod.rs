//! The paper's comparison (§V; ALGORITHM.md §11–§12): the five methods run on one scene's
//! streams, each map scored against the scene's ground truth.
//!
//! [`Method`](seamap_core::Method) names a point-cloud method and a mapping backend; [`run_methods`] fuses the
//! streams once per fusion mode, maps the keyframes with each method and scores the maps
//! with [`score_map`] ([`Scores`]: MAE, RMSE, SD, precision, inlier count, completeness
//! and F-score; time per keyframe); [`render_maps_figure`] draws the maps side by side.

mod figure;
mod glyphs;
mod methods;
mod metrics;

pub use figure::{Panel, render_maps_figure};
pub use methods::{MethodRun, run_methods};
pub use metrics::{Scores, score_map, score_voxels};
