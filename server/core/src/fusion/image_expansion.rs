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

/// A sum of depths (metres) and how many were added.
type DepthSum = (f64, u32);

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
    // §7 averages over a line's Q_s *pixels*: first the mean depth of each pixel's
    // samples (a close feature puts many on one pixel), then the mean over pixels.
    // Keys: (line index, instance or 0, pixel); ordered, so output is deterministic.
    let mut per_pixel: BTreeMap<(u32, u16, (u32, u32)), DepthSum> = BTreeMap::new();
    for s in samples {
        let line = match how.line {
            Line::Column => s.hit.pixel.col,
            Line::Row => s.hit.pixel.row,
        };
        let instance = if how.per_instance { s.hit.label } else { 0 };
        let e = per_pixel
            .entry((line, instance, (s.hit.pixel.col, s.hit.pixel.row)))
            .or_insert((0.0, 0));
        e.0 += s.hit.depth;
        e.1 += 1;
    }
    let mut depths: BTreeMap<(u32, u16), DepthSum> = BTreeMap::new();
    for ((line, instance, _), (sum, count)) in per_pixel {
        let e = depths.entry((line, instance)).or_insert((0.0, 0));
        e.0 += sum / f64::from(count);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::camera_view::PixelHit;
    use crate::sensors::{LabelImage, RayTable};

    fn sample(col: u32, row: u32, depth: f64, label: u16) -> ArcSample {
        ArcSample {
            point: Point::origin(),
            hit: PixelHit {
                pixel: Pixel { col, row },
                depth,
                label,
            },
            feature: 0,
        }
    }

    /// Two regions on rows 100..200: instance 1 in columns 100..150, instance 2 in 300..320.
    fn mask() -> LabelImage {
        let mut labels = vec![0u16; 960 * 540];
        for row in 100..200 {
            for col in 100..150 {
                labels[row * 960 + col] = 1;
            }
            for col in 300..320 {
                labels[row * 960 + col] = 2;
            }
        }
        LabelImage::new(960, 540, labels).unwrap()
    }

    #[test]
    fn columns_get_their_mean_depth_except_prior_pixels() {
        let rig = crate::preset::tank_rig();
        let camera = rig.camera.as_ref().unwrap();
        let rays = RayTable::new(camera.model());
        let mask = mask();
        let view = CameraView::new(camera, &rays, &mask);
        let mut prior = PixelSet::new(960, 540);
        for row in 140..150 {
            prior.insert(Pixel { col: 120, row });
        }
        // Two pixels of column 120: one hit twice at 1.8 m, one once at 2.2 m. The column's
        // depth is the mean over pixels, 2.0 m, not over samples (1.93 m).
        let samples = [
            sample(120, 140, 1.8, 1),
            sample(120, 140, 1.8, 1),
            sample(120, 145, 2.2, 1),
        ];
        let mut taken = PixelSet::new(960, 540);
        let how = Expansion {
            line: Line::Column,
            per_instance: false,
            exclude: Some(&prior),
        };
        let points = expand(&samples, how, &view, &mut taken);
        // Column 120 has 100 region pixels, 10 of them prior.
        assert_eq!(points.len(), 90);
        let to_camera = view.camera_from(&crate::geometry::Transform::identity());
        for p in &points {
            let c = to_camera.apply(p);
            assert!((c.z - 2.0).abs() < 1e-9, "depth {}", c.z);
        }
        // The same pixels are not filled twice.
        assert!(expand(&samples, how, &view, &mut taken).is_empty());
    }

    #[test]
    fn rows_are_filled_per_instance_only_where_an_instance_was_hit() {
        let rig = crate::preset::tank_rig();
        let camera = rig.camera.as_ref().unwrap();
        let rays = RayTable::new(camera.model());
        let mask = mask();
        let view = CameraView::new(camera, &rays, &mask);
        let samples = [sample(130, 150, 1.5, 1)];
        let mut taken = PixelSet::new(960, 540);
        let per_instance = Expansion {
            line: Line::Row,
            per_instance: true,
            exclude: None,
        };
        assert_eq!(
            expand(&samples, per_instance, &view, &mut taken).len(),
            50,
            "instance 1's 50 pixels of row 150"
        );
        let whole_roi = Expansion {
            line: Line::Row,
            per_instance: false,
            exclude: None,
        };
        let mut taken = PixelSet::new(960, 540);
        assert_eq!(
            expand(&samples, whole_roi, &view, &mut taken).len(),
            70,
            "both instances' pixels of row 150"
        );
    }
}
