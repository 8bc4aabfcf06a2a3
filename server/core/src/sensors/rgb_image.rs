//! A colour camera image: 8-bit RGB, row-major, in raw (distorted) camera pixels.

use crate::error::FieldError;
use crate::sensors::camera::image_pixels;

const WHAT: &str = "rgb image";

/// An 8-bit RGB image, three bytes per pixel, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl RgbImage {
    /// Builds an image; `data.len()` must be `3 × width × height`.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self, FieldError> {
        let pixels = image_pixels(WHAT, width, height)?;
        if data.len() != 3 * pixels {
            return Err(FieldError::new(
                WHAT,
                "data",
                format_args!(
                    "has {} bytes, expected 3 × width × height = 3 × {width} × {height} = {}",
                    data.len(),
                    3 * pixels
                ),
            ));
        }
        Ok(Self { width, height, data })
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The bytes, `[r, g, b]` per pixel, row-major.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// The pixel at `(col, row)`.
    pub fn pixel(&self, col: u32, row: u32) -> [u8; 3] {
        let i = 3 * (row as usize * self.width as usize + col as usize);
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_checked_and_pixels_read_back() {
        let err = RgbImage::new(2, 2, vec![0; 11]).unwrap_err().to_string();
        assert!(err.contains("has 11 bytes, expected 3 × width × height"), "{err}");
        assert!(RgbImage::new(0, 2, vec![]).is_err());
        let img = RgbImage::new(2, 1, vec![1, 2, 3, 4, 5, 6]).unwrap();
        assert_eq!(img.pixel(1, 0), [4, 5, 6]);
    }
}
