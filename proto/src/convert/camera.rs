//! Camera images and label masks on the wire.

use crate::v1;

use crate::convert::{u16s_from_le, u16s_to_le};
use seamap_core::error::FieldError;
use seamap_core::formats::{jpeg_image, png_image};
use seamap_core::sensors::{LabelImage, RgbImage};

/// A label mask as a wire message.
pub fn label_image_to_wire(mask: &LabelImage) -> v1::LabelImage {
    v1::LabelImage {
        width: mask.width(),
        height: mask.height(),
        labels_u16_le: u16s_to_le(mask.labels()),
    }
}

/// A validated label mask from a wire message.
pub fn label_image_from_wire(msg: &v1::LabelImage) -> Result<LabelImage, FieldError> {
    let labels = u16s_from_le("label image", "labels_u16_le", "labels", &msg.labels_u16_le)?;
    LabelImage::new(msg.width, msg.height, labels)
}

/// An image as a wire message, PNG-encoded (lossless, and a third of raw RGB or less for
/// camera frames).
pub fn rgb_image_to_wire(image: &RgbImage) -> v1::Image {
    let mut data = Vec::new();
    png_image::write(&mut data, image).expect("encoding into memory cannot fail");
    v1::Image {
        width: image.width(),
        height: image.height(),
        encoding: v1::ImageEncoding::Png as i32,
        data,
    }
}

/// A decoded image from a wire message (raw RGB8, PNG or JPEG), whose size must match the
/// message's `width` and `height`: an encoded image whose own header says more pixels is
/// refused before it is decoded.
pub fn rgb_image_from_wire(msg: &v1::Image) -> Result<RgbImage, FieldError> {
    const WHAT: &str = "image";
    let pixels = msg.width as usize * msg.height as usize;
    let image = match v1::ImageEncoding::try_from(msg.encoding) {
        Ok(v1::ImageEncoding::Rgb8) => RgbImage::new(msg.width, msg.height, msg.data.clone())?,
        Ok(v1::ImageEncoding::Png) => png_image::read(std::io::Cursor::new(&msg.data), pixels)
            .map_err(|e| FieldError::new(WHAT, "data", format_args!("is not a readable PNG: {e}")))?,
        Ok(v1::ImageEncoding::Jpeg) => {
            jpeg_image::read(msg.data.as_slice(), pixels).map_err(|e| FieldError::new(WHAT, "data", e))?
        }
        _ => {
            return Err(FieldError::new(
                WHAT,
                "encoding",
                format_args!("is {}; expected IMAGE_ENCODING_RGB8, _PNG or _JPEG", msg.encoding),
            ));
        }
    };
    if (image.width(), image.height()) != (msg.width, msg.height) {
        return Err(FieldError::new(
            WHAT,
            "width",
            format_args!(
                "says {} × {} but the data decodes to {} × {}",
                msg.width,
                msg.height,
                image.width(),
                image.height()
            ),
        ));
    }
    Ok(image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_and_images_survive_the_wire_and_mismatches_are_named() {
        let mask = LabelImage::new(3, 2, vec![0, 1, 2, 3, 65535, 0]).unwrap();
        assert_eq!(label_image_from_wire(&label_image_to_wire(&mask)).unwrap(), mask);
        let image = RgbImage::new(2, 2, (0..12).collect()).unwrap();
        let wire = rgb_image_to_wire(&image);
        assert_eq!(rgb_image_from_wire(&wire).unwrap(), image);
        let raw = v1::Image {
            width: 2,
            height: 2,
            encoding: v1::ImageEncoding::Rgb8 as i32,
            data: image.data().to_vec(),
        };
        assert_eq!(rgb_image_from_wire(&raw).unwrap(), image);
        let smaller = v1::Image {
            width: 1,
            height: 1,
            ..wire.clone()
        };
        let err = rgb_image_from_wire(&smaller).unwrap_err().to_string();
        assert!(err.contains("2 × 2 exceeds 1 pixels; not decoded"), "{err}");
        let lying = v1::Image { width: 4, ..wire };
        assert!(
            rgb_image_from_wire(&lying)
                .unwrap_err()
                .to_string()
                .contains("decodes to 2 × 2")
        );
        let garbage = v1::Image {
            data: b"junk".to_vec(),
            ..raw
        };
        let err = rgb_image_from_wire(&v1::Image {
            encoding: v1::ImageEncoding::Png as i32,
            ..garbage
        })
        .unwrap_err()
        .to_string();
        assert!(err.contains("not a readable PNG"), "{err}");
    }
}
