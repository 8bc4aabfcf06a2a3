//! PNG encoding and decoding of 8-bit RGB images (camera frames, figures), and grey
//! images (occupancy grids).

use std::io::Write;

use thiserror::Error;

use crate::error::FieldError;
use crate::sensors::{MAX_IMAGE_PIXELS, RgbImage};

/// Why a PNG could not be read or written.
#[derive(Debug, Error)]
pub enum PngError {
    /// The encoder or decoder failed.
    #[error("png: {0}")]
    Codec(String),
    /// The file decoded to something that is not an 8-bit RGB(A) or grey image.
    #[error("png: {0}")]
    Unsupported(String),
    /// The decoded image is not a valid image.
    #[error(transparent)]
    Image(#[from] FieldError),
}

/// Writes `image` as an 8-bit RGB PNG.
pub fn write(out: impl Write, image: &RgbImage) -> Result<(), PngError> {
    let mut encoder = png::Encoder::new(out, image.width(), image.height());
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    // Camera frames are noisy: harder compression buys little and costs several times the time.
    encoder.set_compression(png::Compression::Fast);
    let codec = |e: png::EncodingError| PngError::Codec(e.to_string());
    let mut writer = encoder.write_header().map_err(codec)?;
    writer.write_image_data(image.data()).map_err(codec)?;
    writer.finish().map_err(codec)
}

/// Writes `pixels` (`width × height`, row by row from the top) as an 8-bit grey PNG.
pub fn write_grey(out: impl Write, width: u32, height: u32, pixels: &[u8]) -> Result<(), PngError> {
    let mut encoder = png::Encoder::new(out, width, height);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Eight);
    let codec = |e: png::EncodingError| PngError::Codec(e.to_string());
    let mut writer = encoder.write_header().map_err(codec)?;
    writer.write_image_data(pixels).map_err(codec)?;
    writer.finish().map_err(codec)
}

/// Reads an 8-bit PNG (RGB, RGBA — alpha dropped — or grey) as RGB. Images over
/// `max_pixels` (and [`MAX_IMAGE_PIXELS`]) are refused from their header, before they
/// are decoded.
pub fn read(input: impl std::io::BufRead + std::io::Seek, max_pixels: usize) -> Result<RgbImage, PngError> {
    let codec = |e: png::DecodingError| PngError::Codec(e.to_string());
    let mut decoder = png::Decoder::new(input);
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(codec)?;
    let (width, height) = (reader.info().width, reader.info().height);
    let max = max_pixels.min(MAX_IMAGE_PIXELS);
    if width as usize * height as usize > max {
        return Err(PngError::Unsupported(format!(
            "{width} × {height} exceeds {max} pixels; not decoded"
        )));
    }
    let mut buf = vec![
        0;
        reader
            .output_buffer_size()
            .ok_or_else(|| PngError::Unsupported("too large".into()))?
    ];
    let frame = reader.next_frame(&mut buf).map_err(codec)?;
    let bytes = &buf[..frame.buffer_size()];
    let rgb: Vec<u8> = match frame.color_type {
        png::ColorType::Rgb => bytes.to_vec(),
        png::ColorType::Rgba => bytes.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        png::ColorType::Grayscale => bytes.iter().flat_map(|&g| [g, g, g]).collect(),
        png::ColorType::GrayscaleAlpha => bytes.chunks_exact(2).flat_map(|p| [p[0], p[0], p[0]]).collect(),
        other => return Err(PngError::Unsupported(format!("colour type {other:?}"))),
    };
    Ok(RgbImage::new(width, height, rgb)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_image_survives_a_round_trip_and_garbage_is_refused() {
        let data: Vec<u8> = (0..3 * 7 * 5).map(|i| (i * 37 % 251) as u8).collect();
        let image = RgbImage::new(7, 5, data).unwrap();
        let mut bytes = Vec::new();
        write(&mut bytes, &image).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert_eq!(
            read(std::io::Cursor::new(&bytes), MAX_IMAGE_PIXELS).unwrap(),
            image
        );
        let err = read(std::io::Cursor::new(b"not a png".as_slice()), MAX_IMAGE_PIXELS).unwrap_err();
        assert!(err.to_string().starts_with("png: "), "{err}");
        let err = read(std::io::Cursor::new(&bytes), 34).unwrap_err();
        assert_eq!(err.to_string(), "png: 7 × 5 exceeds 34 pixels; not decoded");
    }
}
