//! Segmentation as an instance label image in raw camera pixels.

use crate::error::FieldError;
use crate::sensors::Pixel;
use crate::sensors::camera::image_pixels;

const WHAT: &str = "label image";

/// Regions of interest R: label 0 is background, `k ≥ 1` is instance `k`. Row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelImage {
    width: u32,
    height: u32,
    labels: Vec<u16>,
    has_regions: bool,
}

impl LabelImage {
    /// Builds a label image; `labels.len()` must be `width × height`.
    pub fn new(width: u32, height: u32, labels: Vec<u16>) -> Result<Self, FieldError> {
        if width == 0 {
            return Err(FieldError::new(WHAT, "width", "must be at least 1"));
        }
        if height == 0 {
            return Err(FieldError::new(WHAT, "height", "must be at least 1"));
        }
        let expected = width as usize * height as usize;
        if labels.len() != expected {
            return Err(FieldError::new(
                WHAT,
                "labels",
                format_args!(
                    "has {} pixels, expected width × height = {width} × {height} = {expected}",
                    labels.len()
                ),
            ));
        }
        let has_regions = labels.iter().any(|&l| l != 0);
        Ok(Self {
            width,
            height,
            labels,
            has_regions,
        })
    }

    /// An image with no region at all.
    pub fn empty(width: u32, height: u32) -> Result<Self, FieldError> {
        let pixels = image_pixels(WHAT, width, height)?;
        Self::new(width, height, vec![0; pixels])
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// True when at least one pixel belongs to a region (R is not empty).
    pub fn has_regions(&self) -> bool {
        self.has_regions
    }
    /// The labels, row-major.
    pub fn labels(&self) -> &[u16] {
        &self.labels
    }

    /// The label of a pixel inside the image.
    #[inline]
    pub fn label(&self, px: Pixel) -> u16 {
        self.labels[self.index(px)]
    }

    /// Row-major index of a pixel inside the image.
    #[inline]
    pub fn index(&self, px: Pixel) -> usize {
        px.row as usize * self.width as usize + px.col as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_labels_row_major() {
        let img = LabelImage::new(3, 2, vec![0, 0, 0, 0, 2, 0]).unwrap();
        assert!(img.has_regions());
        assert_eq!(img.label(Pixel { col: 1, row: 1 }), 2);
        assert_eq!(img.label(Pixel { col: 1, row: 0 }), 0);
        assert!(!LabelImage::empty(3, 2).unwrap().has_regions());
    }

    #[test]
    fn refuses_a_size_mismatch() {
        let e = LabelImage::new(3, 2, vec![0; 5]).unwrap_err();
        assert_eq!(e.field, "labels");
        assert_eq!(LabelImage::new(0, 2, vec![]).unwrap_err().field, "width");
    }
}
