//! From a YOLO-seg model's two outputs to instances and a label image in source pixels
//! (ALGORITHM.md §4, FORMATS.md "YOLOv8 / YOLO11 segmentation"): score threshold,
//! class-aware NMS, mask coefficients × prototypes, crop to the box, bilinear upsampling and
//! the exact inverse of the letterbox.

use thiserror::Error;

use crate::Letterbox;
use crate::letterbox::taps;
use seamap_core::sensors::LabelImage;

/// Mask coefficients per detection in the Ultralytics layout.
pub const MASK_COEFFICIENTS: usize = 32;

/// Why the outputs could not be decoded.
#[derive(Debug, Error, PartialEq)]
pub enum DecodeError {
    /// An output's shape does not fit the layout.
    #[error("model output {output}: {reason}")]
    Shape {
        /// `output0` or `output1`.
        output: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

/// How detections are kept.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeParams {
    /// Smallest class score kept (0.25).
    pub score_threshold: f32,
    /// IoU above which a lower-scored box of the same class is suppressed (0.7).
    pub iou_threshold: f32,
    /// Most instances kept per frame (100).
    pub max_instances: usize,
    /// Only these classes, when given.
    pub classes: Option<Vec<usize>>,
}

impl Default for DecodeParams {
    fn default() -> Self {
        Self {
            score_threshold: 0.25,
            iou_threshold: 0.7,
            max_instances: 100,
            classes: None,
        }
    }
}

/// One instance found in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// Its id in the label image (1, 2, … in falling score).
    pub label: u16,
    /// Class index into the model's `names`.
    pub class: usize,
    /// Class score, 0–1.
    pub score: f32,
    /// Box `[x1, y1, x2, y2]` in source-image pixels (continuous, edges at integers).
    pub bbox: [f64; 4],
    /// Pixels its mask covers in the label image.
    pub pixels: usize,
}

/// A segmented frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// Instance ids per source pixel, 0 for background; where masks overlap, the
    /// higher-scored instance keeps the pixel.
    pub labels: LabelImage,
    /// The instances, in falling score.
    pub instances: Vec<Instance>,
}

/// The shapes of a model's outputs: `output0 [1, 4 + classes + 32, anchors]`,
/// `output1 [1, 32, proto_h, proto_w]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputLayout {
    /// Number of classes.
    pub classes: usize,
    /// Number of anchors (8400 at 640 × 640).
    pub anchors: usize,
    /// Prototype mask size, `(width, height)`.
    pub proto: (usize, usize),
}

impl OutputLayout {
    /// Checks two output shapes against the layout and reads it from them.
    pub fn from_shapes(output0: &[usize], output1: &[usize]) -> Result<Self, DecodeError> {
        let shape = |output, reason: String| DecodeError::Shape { output, reason };
        let [1, rows, anchors] = *output0 else {
            return Err(shape(
                "output0",
                format!("shape {output0:?}, expected [1, 4 + classes + 32, anchors]"),
            ));
        };
        let [1, coefficients, proto_h, proto_w] = *output1 else {
            return Err(shape(
                "output1",
                format!("shape {output1:?}, expected [1, 32, height, width]"),
            ));
        };
        if coefficients != MASK_COEFFICIENTS {
            return Err(shape(
                "output1",
                format!("has {coefficients} prototypes, expected 32"),
            ));
        }
        if rows <= 4 + MASK_COEFFICIENTS {
            return Err(shape(
                "output0",
                format!("has {rows} rows per anchor, expected 4 box + ≥ 1 class + 32 mask values"),
            ));
        }
        if anchors == 0 || proto_h == 0 || proto_w == 0 {
            return Err(shape("output0", "has no anchors or empty prototypes".into()));
        }
        Ok(Self {
            classes: rows - 4 - MASK_COEFFICIENTS,
            anchors,
            proto: (proto_w, proto_h),
        })
    }
}

/// A kept detection in input pixels, before its mask is drawn.
struct Candidate {
    anchor: usize,
    class: usize,
    score: f32,
    /// `[x1, y1, x2, y2]`, input pixels.
    bbox: [f32; 4],
}

/// Decodes one frame's outputs (`output0` and `output1` flattened row-major, shapes as in
/// `layout`) for a source image placed by `letterbox`.
pub fn decode(
    output0: &[f32],
    output1: &[f32],
    layout: OutputLayout,
    letterbox: &Letterbox,
    params: &DecodeParams,
) -> Result<Segmentation, DecodeError> {
    let n = layout.anchors;
    let rows = 4 + layout.classes + MASK_COEFFICIENTS;
    if output0.len() != rows * n {
        return Err(DecodeError::Shape {
            output: "output0",
            reason: format!("has {} values, expected {rows} × {n}", output0.len()),
        });
    }
    let (pw, ph) = layout.proto;
    if output1.len() != MASK_COEFFICIENTS * pw * ph {
        return Err(DecodeError::Shape {
            output: "output1",
            reason: format!("has {} values, expected 32 × {ph} × {pw}", output1.len()),
        });
    }
    let at = |row: usize, anchor: usize| output0[row * n + anchor];
    // Best class per anchor over the threshold.
    let mut candidates: Vec<Candidate> = (0..n)
        .filter_map(|a| {
            let (class, score) = (0..layout.classes)
                .filter(|c| params.classes.as_ref().is_none_or(|keep| keep.contains(c)))
                .map(|c| (c, at(4 + c, a)))
                .fold(None, |best: Option<(usize, f32)>, (c, s)| match best {
                    Some((_, b)) if b >= s => best,
                    _ => Some((c, s)),
                })?;
            let (cx, cy, w, h) = (at(0, a), at(1, a), at(2, a), at(3, a));
            // A box with no area (or no number) cannot hold a mask, whatever its score.
            let boxed = [cx, cy, w, h].iter().all(|v| v.is_finite()) && w > 0.0 && h > 0.0;
            (boxed && score > params.score_threshold).then_some(Candidate {
                anchor: a,
                class,
                score,
                bbox: [cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h],
            })
        })
        .collect();
    // Class-aware NMS, highest score first (ties by anchor, so the result is deterministic).
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.anchor.cmp(&b.anchor)));
    let mut kept: Vec<Candidate> = Vec::new();
    for c in candidates {
        if kept.len() == params.max_instances {
            break;
        }
        if !kept
            .iter()
            .any(|k| k.class == c.class && iou(&k.bbox, &c.bbox) > params.iou_threshold)
        {
            kept.push(c);
        }
    }
    // Masks, drawn straight into source pixels: each source pixel centre maps through the
    // letterbox into input and then prototype coordinates, where the instance's logit is
    // sampled bilinearly.
    let (sw, sh) = letterbox.source;
    let mut labels = vec![0u16; sw as usize * sh as usize];
    let (in_w, in_h) = (f64::from(letterbox.input.0), f64::from(letterbox.input.1));
    let mut instances = Vec::with_capacity(kept.len());
    for c in &kept {
        let label = (instances.len() + 1) as u16;
        let coefficients: Vec<f32> = (0..MASK_COEFFICIENTS)
            .map(|i| at(4 + layout.classes + i, c.anchor))
            .collect();
        let logit = |px: usize, py: usize| -> f32 {
            (0..MASK_COEFFICIENTS)
                .map(|i| coefficients[i] * output1[(i * ph + py) * pw + px])
                .sum()
        };
        // The box in source pixels, and the source pixels it covers.
        let (x1, y1) = letterbox.to_source(f64::from(c.bbox[0]), f64::from(c.bbox[1]));
        let (x2, y2) = letterbox.to_source(f64::from(c.bbox[2]), f64::from(c.bbox[3]));
        let (x1, y1) = (x1.clamp(0.0, f64::from(sw)), y1.clamp(0.0, f64::from(sh)));
        let (x2, y2) = (x2.clamp(0.0, f64::from(sw)), y2.clamp(0.0, f64::from(sh)));
        // Logits of the prototype cells the box touches, computed once.
        let cell = |v: f64, size: f64, cells: usize| {
            ((v / size * cells as f64) - 0.5).clamp(0.0, (cells - 1) as f64)
        };
        let (ix1, iy1) = letterbox.to_input(x1, y1);
        let (ix2, iy2) = letterbox.to_input(x2, y2);
        let (cx0, cx1) = (
            cell(ix1, in_w, pw).floor() as usize,
            (cell(ix2, in_w, pw).ceil() as usize).min(pw - 1),
        );
        let (cy0, cy1) = (
            cell(iy1, in_h, ph).floor() as usize,
            (cell(iy2, in_h, ph).ceil() as usize).min(ph - 1),
        );
        if x2 <= x1 || y2 <= y1 || cx1 < cx0 || cy1 < cy0 {
            continue; // the box lies outside the frame
        }
        let cw = cx1 - cx0 + 1;
        let mut cells = vec![0f32; cw * (cy1 - cy0 + 1)];
        for py in cy0..=cy1 {
            for px in cx0..=cx1 {
                cells[(py - cy0) * cw + px - cx0] = logit(px, py);
            }
        }
        // The letterbox is separable: each column's and each row's bilinear taps into the
        // box's cells are found once, not once per pixel.
        let axis_taps = |range: std::ops::Range<u32>,
                         lo: f64,
                         hi: f64,
                         along_x: bool|
         -> Vec<Option<(usize, usize, f32)>> {
            range
                .map(|p| {
                    let f = f64::from(p) + 0.5;
                    if f < lo || f > hi {
                        return None;
                    }
                    let (i, cells_n, size, c0, c1) = if along_x {
                        (letterbox.to_input(f, 0.0).0, pw, in_w, cx0, cx1)
                    } else {
                        (letterbox.to_input(0.0, f).1, ph, in_h, cy0, cy1)
                    };
                    let (g0, g1, w) = taps(i / size * cells_n as f64 - 0.5, cells_n);
                    Some((g0.clamp(c0, c1) - c0, g1.clamp(c0, c1) - c0, w as f32))
                })
                .collect()
        };
        let (px0, px1) = (x1.floor() as u32, (x2.ceil() as u32).min(sw));
        let (py0, py1) = (y1.floor() as u32, (y2.ceil() as u32).min(sh));
        let columns = axis_taps(px0..px1, x1, x2, true);
        let rows = axis_taps(py0..py1, y1, y2, false);
        let mut pixels = 0;
        for (y, row) in (py0..py1).zip(&rows) {
            let Some((r0, r1, wy)) = *row else { continue };
            let (top_cells, bottom_cells) = (&cells[r0 * cw..(r0 + 1) * cw], &cells[r1 * cw..(r1 + 1) * cw]);
            let line = y as usize * sw as usize;
            for (x, column) in (px0..px1).zip(&columns) {
                let Some((c0, c1, wx)) = *column else { continue };
                let i = line + x as usize;
                if labels[i] != 0 {
                    continue;
                }
                let top = top_cells[c0] * (1.0 - wx) + top_cells[c1] * wx;
                let bottom = bottom_cells[c0] * (1.0 - wx) + bottom_cells[c1] * wx;
                if top * (1.0 - wy) + bottom * wy > 0.0 {
                    labels[i] = label;
                    pixels += 1;
                }
            }
        }
        instances.push(Instance {
            label,
            class: c.class,
            score: c.score,
            bbox: [x1, y1, x2, y2],
            pixels,
        });
    }
    Ok(Segmentation {
        labels: LabelImage::new(sw, sh, labels).expect("the source size is a valid image size"),
        instances,
    })
}

/// Intersection over union of two `[x1, y1, x2, y2]` boxes.
fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let area = |r: &[f32; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Outputs of a 64 × 64 model with 2 classes and 16 × 16 prototypes: prototype 0 is +1
    /// inside the disk of radius 8 input pixels about (24, 32) and −1 elsewhere; prototype
    /// 1 is −1 everywhere. Each anchor is `(cx, cy, w, h, class scores, coefficient 0, 1)`.
    fn outputs(anchors: &[([f32; 4], [f32; 2], [f32; 2])]) -> (Vec<f32>, Vec<f32>, OutputLayout) {
        let layout = OutputLayout {
            classes: 2,
            anchors: anchors.len(),
            proto: (16, 16),
        };
        let rows = 4 + 2 + MASK_COEFFICIENTS;
        let mut out0 = vec![0f32; rows * anchors.len()];
        for (a, (b, s, m)) in anchors.iter().enumerate() {
            let values = b.iter().chain(s).chain(m);
            for (row, v) in values.enumerate() {
                out0[row * anchors.len() + a] = *v;
            }
        }
        let mut out1 = vec![0f32; MASK_COEFFICIENTS * 256];
        for py in 0..16 {
            for px in 0..16 {
                // Cell centres in input pixels.
                let (x, y) = ((px as f32 + 0.5) * 4.0, (py as f32 + 0.5) * 4.0);
                let inside = (x - 24.0).powi(2) + (y - 32.0).powi(2) < 64.0;
                out1[py * 16 + px] = if inside { 1.0 } else { -1.0 };
                out1[256 + py * 16 + px] = -1.0;
            }
        }
        (out0, out1, layout)
    }

    #[test]
    fn a_mask_lands_where_its_disk_is_in_the_source_image_despite_the_padding() {
        // A 128 × 64 source: scale 1/2, content 64 × 32 at row 16.
        let lb = Letterbox::fit((128, 64), (64, 64));
        assert_eq!(lb.offset, (0, 16));
        let (o0, o1, layout) = outputs(&[([24.0, 32.0, 20.0, 20.0], [0.9, 0.1], [1.0, 0.0])]);
        let s = decode(&o0, &o1, layout, &lb, &DecodeParams::default()).unwrap();
        assert_eq!(s.instances.len(), 1);
        let inst = &s.instances[0];
        assert_eq!((inst.label, inst.class, inst.score), (1, 0, 0.9));
        // The box: input (14..34, 22..42) → source (28..68, 12..52).
        assert_eq!(inst.bbox, [28.0, 12.0, 68.0, 52.0]);
        // The disk: input centre (24, 32), radius 8 → source (48, 32), radius 16.
        let (mut both, mut either) = (0, 0);
        for y in 0..64u32 {
            for x in 0..128u32 {
                let truth = (f64::from(x) + 0.5 - 48.0).powi(2) + (f64::from(y) + 0.5 - 32.0).powi(2) < 256.0;
                let got = s.labels.labels()[(y * 128 + x) as usize] == 1;
                both += usize::from(truth && got);
                either += usize::from(truth || got);
            }
        }
        // The prototypes are coarse (one cell is 8 source pixels), so the disk comes out a
        // rounded polygon: the shape is close, and its centre is exact — forgetting the
        // 16 rows of padding would move it by 32 source rows.
        let iou = both as f64 / either as f64;
        assert!(iou > 0.85, "IoU {iou}");
        let (mut sx, mut sy, mut count) = (0.0, 0.0, 0.0);
        for (i, l) in s.labels.labels().iter().enumerate() {
            if *l == 1 {
                sx += (i % 128) as f64 + 0.5;
                sy += (i / 128) as f64 + 0.5;
                count += 1.0;
            }
        }
        let (cx, cy) = (sx / count, sy / count);
        assert!(
            (cx - 48.0).abs() < 0.5 && (cy - 32.0).abs() < 0.5,
            "centre ({cx}, {cy})"
        );
        assert_eq!(inst.pixels, s.labels.labels().iter().filter(|l| **l == 1).count());
    }

    #[test]
    fn boxes_without_area_or_outside_the_frame_give_no_instance() {
        let lb = Letterbox::fit((64, 64), (64, 64));
        let disk = [1.0, 0.0];
        let (o0, o1, layout) = outputs(&[
            ([24.0, 32.0, -2.0e6, 20.0], [0.9, 0.0], disk),
            ([24.0, 32.0, 20.0, 0.0], [0.9, 0.0], disk),
            ([f32::NAN, 32.0, 20.0, 20.0], [0.9, 0.0], disk),
            ([500.0, 500.0, 20.0, 20.0], [0.9, 0.0], disk),
            ([24.0, 32.0, 20.0, 20.0], [0.0, 0.5], disk),
        ]);
        let s = decode(&o0, &o1, layout, &lb, &DecodeParams::default()).unwrap();
        let found: Vec<(u16, usize)> = s.instances.iter().map(|i| (i.label, i.class)).collect();
        assert_eq!(found, vec![(1, 1)]);
    }

    #[test]
    fn nms_is_class_aware_and_thresholds_and_filters_apply() {
        let lb = Letterbox::fit((64, 64), (64, 64));
        let disk = [1.0, 0.0];
        let (o0, o1, layout) = outputs(&[
            ([24.0, 32.0, 20.0, 20.0], [0.8, 0.0], disk),
            // Same class, nearly the same box: suppressed.
            ([25.0, 32.0, 20.0, 20.0], [0.7, 0.0], disk),
            // Other class, same box: kept, but the first instance keeps the shared pixels.
            ([24.0, 32.0, 20.0, 20.0], [0.0, 0.6], disk),
            // Under the score threshold.
            ([50.0, 50.0, 10.0, 10.0], [0.2, 0.1], disk),
        ]);
        let s = decode(&o0, &o1, layout, &lb, &DecodeParams::default()).unwrap();
        let found: Vec<(u16, usize)> = s.instances.iter().map(|i| (i.label, i.class)).collect();
        assert_eq!(found, vec![(1, 0), (2, 1)]);
        assert!(s.instances[0].pixels > 150 && s.instances[1].pixels == 0);
        let only_class_1 = DecodeParams {
            classes: Some(vec![1]),
            ..DecodeParams::default()
        };
        let s = decode(&o0, &o1, layout, &lb, &only_class_1).unwrap();
        assert_eq!(s.instances.len(), 1);
        assert_eq!((s.instances[0].class, s.instances[0].label), (1, 1));
        assert!(s.instances[0].pixels > 150);
        // Nothing over the threshold: an empty label image.
        let (o0, o1, layout) = outputs(&[([24.0, 32.0, 20.0, 20.0], [0.1, 0.2], disk)]);
        let s = decode(&o0, &o1, layout, &lb, &DecodeParams::default()).unwrap();
        assert!(s.instances.is_empty() && s.labels.labels().iter().all(|l| *l == 0));
    }

    #[test]
    fn wrong_shapes_are_refused_with_the_output_named() {
        assert_eq!(
            OutputLayout::from_shapes(&[1, 38, 8400], &[1, 32, 160, 160]).unwrap(),
            OutputLayout {
                classes: 2,
                anchors: 8400,
                proto: (160, 160)
            }
        );
        let coco = OutputLayout::from_shapes(&[1, 116, 8400], &[1, 32, 160, 160]).unwrap();
        assert_eq!(coco.classes, 80);
        let err = OutputLayout::from_shapes(&[1, 36, 8400], &[1, 32, 160, 160]).unwrap_err();
        assert!(err.to_string().contains("output0"), "{err}");
        let err = OutputLayout::from_shapes(&[1, 38, 8400], &[1, 16, 160, 160]).unwrap_err();
        assert!(
            err.to_string().contains("output1") && err.to_string().contains("16 prototypes"),
            "{err}"
        );
        let err = OutputLayout::from_shapes(&[84, 8400], &[1, 32, 160, 160]).unwrap_err();
        assert!(
            err.to_string()
                .contains("expected [1, 4 + classes + 32, anchors]"),
            "{err}"
        );
        let (o0, o1, layout) = outputs(&[([24.0, 32.0, 20.0, 20.0], [0.9, 0.0], [1.0, 0.0])]);
        let lb = Letterbox::fit((64, 64), (64, 64));
        let err = decode(&o0[1..], &o1, layout, &lb, &DecodeParams::default()).unwrap_err();
        assert!(err.to_string().contains("output0"), "{err}");
    }
}
