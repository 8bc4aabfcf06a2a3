//! The centred letterbox YOLO models are fed (ALGORITHM.md §4), and its exact inverse.

use seamap_core::sensors::RgbImage;

/// Grey of the padding, per channel (Ultralytics' 114).
pub const PAD_VALUE: u8 = 114;

/// How a source image sits in the model's input: scaled by `scale` (the same on both
/// axes) into a `content` rectangle centred in `input`, padded around.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Source image size, pixels.
    pub source: (u32, u32),
    /// Model input size, pixels.
    pub input: (u32, u32),
    /// Top-left corner of the scaled image inside the input, pixels.
    pub offset: (u32, u32),
    /// Size of the scaled image inside the input, pixels.
    pub content: (u32, u32),
}

impl Letterbox {
    /// Fits `source` into `input`, as Ultralytics does: the largest scale that fits, the
    /// scaled size rounded, the padding split evenly (the odd pixel goes right / below).
    pub fn fit(source: (u32, u32), input: (u32, u32)) -> Self {
        let scale = (f64::from(input.0) / f64::from(source.0)).min(f64::from(input.1) / f64::from(source.1));
        let content = (
            ((f64::from(source.0) * scale).round() as u32).clamp(1, input.0),
            ((f64::from(source.1) * scale).round() as u32).clamp(1, input.1),
        );
        let offset = ((input.0 - content.0) / 2, (input.1 - content.1) / 2);
        Self {
            source,
            input,
            offset,
            content,
        }
    }

    /// Input coordinates (continuous, pixel centres at +0.5) of a source point.
    pub fn to_input(&self, x: f64, y: f64) -> (f64, f64) {
        (
            f64::from(self.offset.0) + x * f64::from(self.content.0) / f64::from(self.source.0),
            f64::from(self.offset.1) + y * f64::from(self.content.1) / f64::from(self.source.1),
        )
    }

    /// Source coordinates of an input point: the exact inverse of [`Letterbox::to_input`].
    pub fn to_source(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - f64::from(self.offset.0)) * f64::from(self.source.0) / f64::from(self.content.0),
            (y - f64::from(self.offset.1)) * f64::from(self.source.1) / f64::from(self.content.1),
        )
    }

    /// The model's input tensor, `[1, 3, H, W]` row-major: the image resized bilinearly
    /// (half-pixel centres) into the content rectangle, padding elsewhere, RGB / 255.
    pub fn tensor(&self, image: &RgbImage) -> Vec<f32> {
        let (w, h) = (self.input.0 as usize, self.input.1 as usize);
        let plane = w * h;
        let mut out = vec![f32::from(PAD_VALUE) / 255.0; 3 * plane];
        let (sw, sh) = (image.width() as usize, image.height() as usize);
        let data = image.data();
        if self.content == self.source {
            // Unscaled: every tap falls on a pixel centre, so the resize is a copy.
            for y in 0..sh {
                let row = (self.offset.1 as usize + y) * w + self.offset.0 as usize;
                for (x, rgb) in data[3 * y * sw..3 * (y + 1) * sw].chunks_exact(3).enumerate() {
                    for c in 0..3 {
                        out[c * plane + row + x] = f32::from(rgb[c]) / 255.0;
                    }
                }
            }
            return out;
        }
        // The source columns of each content column, the same on every row.
        let columns: Vec<(usize, usize, f64)> = (0..self.content.0 as usize)
            .map(|u| {
                taps(
                    self.to_source((self.offset.0 as usize + u) as f64 + 0.5, 0.0).0 - 0.5,
                    sw,
                )
            })
            .collect();
        for v in 0..self.content.1 as usize {
            let (_, sy) = self.to_source(0.0, (self.offset.1 as usize + v) as f64 + 0.5);
            let (y0, y1, fy) = taps(sy - 0.5, sh);
            for (u, &(x0, x1, fx)) in columns.iter().enumerate() {
                let at = |x: usize, y: usize, c: usize| f64::from(data[3 * (y * sw + x) + c]);
                let i = (self.offset.1 as usize + v) * w + self.offset.0 as usize + u;
                for c in 0..3 {
                    let top = at(x0, y0, c) * (1.0 - fx) + at(x1, y0, c) * fx;
                    let bottom = at(x0, y1, c) * (1.0 - fx) + at(x1, y1, c) * fx;
                    out[c * plane + i] = ((top * (1.0 - fy) + bottom * fy) / 255.0) as f32;
                }
            }
        }
        out
    }
}

/// The two neighbouring samples of continuous index `s` (sample centres at integers) in
/// `0..n`, clamped at the edges, and the weight of the second.
pub(crate) fn taps(s: f64, n: usize) -> (usize, usize, f64) {
    let s = s.clamp(0.0, (n - 1) as f64);
    let i0 = s.floor() as usize;
    let i1 = (i0 + 1).min(n - 1);
    (i0, i1, s - i0 as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unscaled_frame_is_copied_into_the_padding() {
        // 4 × 2 into 4 × 4: unscaled, one row of padding above and below.
        let image = RgbImage::new(4, 2, (0..24).map(|v| (v * 10) as u8).collect()).unwrap();
        let lb = Letterbox::fit((4, 2), (4, 4));
        assert_eq!((lb.content, lb.offset), ((4, 2), (0, 1)));
        let tensor = lb.tensor(&image);
        let plane = 16;
        for (c, y, x) in [(0, 1, 0), (1, 1, 3), (2, 2, 2)] {
            let source = image.data()[3 * ((y - 1) * 4 + x) + c];
            assert_eq!(tensor[c * plane + y * 4 + x], f32::from(source) / 255.0);
        }
        let pad = f32::from(PAD_VALUE) / 255.0;
        assert!(tensor[..4].iter().chain(&tensor[12..16]).all(|v| *v == pad));
    }

    #[test]
    fn a_wide_frame_is_padded_above_and_below_and_maps_back_exactly() {
        // 960 × 540 into 640 × 640: scale 2/3, 640 × 360 content, 140 rows of padding each side.
        let lb = Letterbox::fit((960, 540), (640, 640));
        assert_eq!((lb.content, lb.offset), ((640, 360), (0, 140)));
        let (x, y) = lb.to_input(480.0, 270.0);
        assert_eq!((x, y), (320.0, 320.0));
        for (sx, sy) in [(0.0, 0.0), (959.5, 539.5), (123.25, 77.75)] {
            let (ix, iy) = lb.to_input(sx, sy);
            let (bx, by) = lb.to_source(ix, iy);
            assert!((bx - sx).abs() < 1e-9 && (by - sy).abs() < 1e-9);
        }
        // A tall odd-sized frame: padding left and right, the odd column on the right.
        let lb = Letterbox::fit((301, 640), (640, 640));
        assert_eq!((lb.content, lb.offset), ((301, 640), (169, 0)));
    }

    #[test]
    fn the_tensor_holds_the_image_in_rgb_planes_inside_grey_padding() {
        // A 4 × 2 image: left half red, right half blue, into 8 × 8.
        let mut data = Vec::new();
        for _row in 0..2 {
            for col in 0..4 {
                data.extend(if col < 2 { [255, 0, 0] } else { [0, 0, 255] });
            }
        }
        let image = RgbImage::new(4, 2, data).unwrap();
        let lb = Letterbox::fit((4, 2), (8, 8));
        assert_eq!((lb.content, lb.offset), ((8, 4), (0, 2)));
        let t = lb.tensor(&image);
        let at = |c: usize, x: usize, y: usize| t[c * 64 + y * 8 + x];
        let pad = 114.0 / 255.0;
        assert_eq!((at(0, 0, 0), at(1, 3, 1), at(2, 7, 7)), (pad, pad, pad));
        assert_eq!((at(0, 0, 3), at(2, 0, 3)), (1.0, 0.0), "red at the left");
        assert_eq!((at(0, 7, 4), at(2, 7, 4)), (0.0, 1.0), "blue at the right");
        // Across the colour edge the resize blends.
        assert!(at(0, 4, 3) > 0.0 && at(0, 4, 3) < 1.0);
    }
}
