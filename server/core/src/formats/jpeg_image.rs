//! JPEG camera frames (decoding only: vehicles that compress send them; seamap writes PNG).

use std::io::Read;

use crate::sensors::{MAX_IMAGE_PIXELS, RgbImage};

/// A JPEG that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum JpegError {
    /// Not a decodable JPEG.
    #[error("not a readable JPEG: {0}")]
    Codec(String),
    /// A JPEG this reader does not take.
    #[error("unsupported JPEG: {0}")]
    Unsupported(String),
}

/// Decodes an 8-bit colour or grey JPEG into RGB. Images over `max_pixels` (and
/// [`MAX_IMAGE_PIXELS`]) are refused from their header, before they are decoded.
pub fn read(input: impl Read, max_pixels: usize) -> Result<RgbImage, JpegError> {
    let mut decoder = jpeg_decoder::Decoder::new(input);
    decoder.read_info().map_err(|e| JpegError::Codec(e.to_string()))?;
    let info = decoder
        .info()
        .ok_or_else(|| JpegError::Codec("no frame header".into()))?;
    let (width, height) = (u32::from(info.width), u32::from(info.height));
    let max = max_pixels.min(MAX_IMAGE_PIXELS);
    if width as usize * height as usize > max {
        return Err(JpegError::Unsupported(format!(
            "{width} × {height} exceeds {max} pixels; not decoded"
        )));
    }
    let pixels = decoder.decode().map_err(|e| JpegError::Codec(e.to_string()))?;
    let rgb = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels,
        jpeg_decoder::PixelFormat::L8 => pixels.iter().flat_map(|&g| [g, g, g]).collect(),
        other => {
            return Err(JpegError::Unsupported(format!(
                "pixel format {other:?}; send 8-bit RGB or grey"
            )));
        }
    };
    RgbImage::new(width, height, rgb).map_err(|e| JpegError::Unsupported(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_colour_jpeg_decodes_close_to_its_pixels_and_garbage_is_refused() {
        let (w, h) = (32u16, 24u16);
        let rgb: Vec<u8> = (0..usize::from(w) * usize::from(h))
            .flat_map(|i| [200, (i % 32 * 8) as u8, 40])
            .collect();
        let mut bytes = Vec::new();
        jpeg_encoder::Encoder::new(&mut bytes, 95)
            .encode(&rgb, w, h, jpeg_encoder::ColorType::Rgb)
            .unwrap();
        let image = read(bytes.as_slice(), MAX_IMAGE_PIXELS).unwrap();
        assert_eq!((image.width(), image.height()), (32, 24));
        let worst = image
            .data()
            .iter()
            .zip(&rgb)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst < 24, "JPEG error {worst} DN");
        let err = read(b"not a jpeg".as_slice(), MAX_IMAGE_PIXELS).unwrap_err();
        assert!(err.to_string().starts_with("not a readable JPEG"), "{err}");
    }
}
