//! Q_e: image expansion (paper §IV-F, ALGORITHM.md §7).
//!
//! The arc samples inside the ROI give camera depths on a few pixels. Along each image
//! line (a column for the horizontal sonar, whose arcs are near-vertical; a row for the
//! vertical sonar) their mean depth is given to the line's other ROI pixels, which are
//! back-projected. This assumes a constant stand-off along the line: the weakest evidence.

use std::collections::BTreeMap;

use crate::fusion::camera_view::{CameraView, PixelSet};
use crate::fusion::elevation_arc::ArcSample;
use crate::geometry::Point;
use crate::sensors::Pixel;

/// Which image lines carry the depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Line {
    /// Columns (horizontal sonar).
    Column,
    /// Rows (vertical sonar).
    Row,
}

/// How one expansion is run.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Expansion<'a> {
    pub line: Line,
    /// Average and fill per instance (a line's depth goes only to pixels of the instance
    /// its samples hit), or over the whole ROI.
    pub per_instance: bool,
    /// Pixels not to fill (the sonar's own prior pixels).
    pub exclude: Option<&'a PixelSet>,
}

/// Fills ROI pixels along lines with the lines' mean sample depth. `taken` keeps at most
/// one point per pixel across calls. Returns vehicle-frame points in line order.
pub(crate) fn expand(
    samples: &[ArcSample],
    how: Expansion,
    view: &CameraView,
    taken: &mut PixelSet,
) -> Vec<Point> {
    // (line index, instance or 0) → (depth sum, count); ordered, so output is deterministic.
    let mut depths: BTreeMap<(u32, u16), (f64, u32)> = BTreeMap::new();
    for s in samples {
        let line = match how.line {
            Line::Column => s.hit.pixel.col,
            Line::Row => s.hit.pixel.row,
        };
        let instance = if how.per_instance { s.hit.label } else { 0 };
        let e = depths.entry((line, instance)).or_insert((0.0, 0));
        e.0 += s.hit.depth;
        e.1 += 1;
    }
    let mask = view.mask();
    let length = match how.line {
        Line::Column => mask.height(),
        Line::Row => mask.width(),
    };
    let mut points = Vec::new();
    for ((line, instance), (sum, count)) in depths {
        let depth = sum / f64::from(count);
        for along in 0..length {
            let pixel = match how.line {
                Line::Column => Pixel {
                    col: line,
                    row: along,
                },
                Line::Row => Pixel {
                    col: along,
                    row: line,
                },
            };
            let label = mask.label(pixel);
            let wanted = if instance == 0 {
                label != 0
            } else {
                label == instance
            };
            if !wanted || how.exclude.is_some_and(|ex| ex.contains(pixel)) || taken.contains(pixel) {
                continue;
            }
            if let Some(p) = view.back_project(pixel, depth) {
                taken.insert(pixel);
                points.push(p);
            }
        }
    }
    points
}
