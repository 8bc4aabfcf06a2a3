//! What ROS 2 messages mean in seamap's frames and types (docs/ros2.md, "Conventions").
//!
//! - Body and odometry frames are REP 103 / 105 (x forward, y left, z up), as seamap's
//!   vehicle frame is: an `Odometry` / `PoseStamped` pose is `T_odom_vehicle` unchanged.
//! - A camera's frame is its optical frame (x right, y down, z forward), as seamap's is.
//! - A `ProjectedSonarImage`'s frame has z forward in the fan, x up (so y to the right);
//!   seamap's sonar frame has x forward, y left, z up. A beam's bearing is therefore
//!   `atan2(−d.y, d.z)` of its direction `d`, positive to the sonar's left.
//! - `header.stamp` is the measurement's time: seconds = `sec + nanosec · 1e−9`.

use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion};
use seamap_core::geometry::{Transform, rigid_transform};
use seamap_core::sensors::{LabelImage, RangeAxis, RgbImage, Samples, SonarPing};

use crate::cdr::CdrError;
use crate::msg::{self, SonarDtype};

/// `T_rossonar_seamapsonar`: seamap's sonar axes in a `ProjectedSonarImage`'s frame
/// (x_seamap = z_ros, y_seamap = −y_ros, z_seamap = x_ros).
pub fn ros_sonar_to_seamap_sonar() -> Transform {
    let m = Matrix3::new(0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    Transform::from_parts(Translation3::identity(), rotation)
}

/// A ROS pose (position, orientation) as a transform, checked as every seamap pose is
/// ([`rigid_transform`]); errors name `position.x` … `orientation.w`.
pub fn transform_from_pose(
    position: &msg::Vector3,
    orientation: &msg::Quaternion,
) -> Result<Transform, CdrError> {
    let q = orientation;
    rigid_transform("pose", [position.x, position.y, position.z], [q.w, q.x, q.y, q.z]).map_err(|e| {
        let field = match e.field.as_str() {
            "x" | "y" | "z" => format!("position.{}", e.field),
            "qw" => "orientation".to_owned(),
            other => format!("orientation.{}", &other[1..]),
        };
        CdrError::new(field, e.reason)
    })
}

/// A `ProjectedSonarImage` as a seamap ping: bearings from `beam_directions`, ranges
/// from `ranges` (each bin's, as the message gives them), samples
/// range-major in any of the message's ten `dtype`s (u8 and u16 kept as they are, the
/// others as f32).
pub fn sonar_ping(m: &msg::ProjectedSonarImage) -> Result<SonarPing, CdrError> {
    let beams = m.beam_directions.len();
    if beams == 0 {
        return Err(CdrError::new(
            "beam_directions",
            "is empty: a ping needs at least one beam",
        ));
    }
    if m.image.beam_count as usize != beams {
        return Err(CdrError::new(
            "image.beam_count",
            format_args!("is {}, but beam_directions has {beams} beams", m.image.beam_count),
        ));
    }
    let bearings: Vec<f64> = m.beam_directions.iter().map(|d| (-d.y).atan2(d.z)).collect();
    if let Some(j) = bearings.iter().position(|b| !b.is_finite()) {
        return Err(CdrError::new(format!("beam_directions[{j}]"), "must be finite"));
    }
    if !(bearings.windows(2).all(|w| w[1] > w[0]) || bearings.windows(2).all(|w| w[1] < w[0])) {
        return Err(CdrError::new(
            "beam_directions",
            "the beams' bearings (atan2(-y, z)) must be strictly monotone",
        ));
    }
    let ranges = m.ranges.len();
    if ranges == 0 {
        return Err(CdrError::new(
            "ranges",
            "is empty: a ping needs at least one range bin",
        ));
    }
    let range_axis = range_axis(&m.ranges)?;
    let dtype = SonarDtype::from_code(m.image.dtype).ok_or_else(|| {
        CdrError::new(
            "image.dtype",
            format_args!(
                "{} is not one of the message's DTYPE_* values (0..=9)",
                m.image.dtype
            ),
        )
    })?;
    let expected = ranges * beams * dtype.size();
    if m.image.data.len() != expected {
        return Err(CdrError::new(
            "image.data",
            format_args!(
                "has {} bytes, expected ranges × beams × {} = {ranges} × {beams} × {} = {expected}",
                m.image.data.len(),
                dtype.size(),
                dtype.size()
            ),
        ));
    }
    let samples = samples(dtype, m.image.is_bigendian, &m.image.data);
    if let Samples::F32(v) = &samples
        && let Some(k) = v.iter().position(|x| !x.is_finite())
    {
        return Err(CdrError::new(
            "image.data",
            format_args!(
                "sample {k} (range bin {}, beam {}) is not finite",
                k / beams,
                k % beams
            ),
        ));
    }
    SonarPing::new(
        m.header.stamp.as_seconds(),
        ranges,
        beams,
        bearings,
        range_axis,
        samples,
    )
    .map_err(|e| CdrError::new(e.field.clone(), e.reason))
}

fn range_axis(ranges: &[f32]) -> Result<RangeAxis, CdrError> {
    let r: Vec<f64> = ranges.iter().map(|&v| f64::from(v)).collect();
    if let Some(i) = r.iter().position(|v| !v.is_finite() || *v < 0.0) {
        return Err(CdrError::new(
            format!("ranges[{i}]"),
            format_args!("must be finite and not negative, got {}", r[i]),
        ));
    }
    if let Some(i) = r.windows(2).position(|w| w[1] <= w[0]) {
        return Err(CdrError::new(
            format!("ranges[{}]", i + 1),
            format_args!("must exceed the bin before it ({} ≤ {})", r[i + 1], r[i]),
        ));
    }
    Ok(RangeAxis::Explicit(r))
}

fn samples(dtype: SonarDtype, big_endian: bool, data: &[u8]) -> Samples {
    fn words<const N: usize>(data: &[u8], big: bool) -> impl Iterator<Item = [u8; N]> + '_ {
        data.chunks_exact(N).map(move |c| {
            let mut w = [0; N];
            w.copy_from_slice(c);
            if big {
                w.reverse();
            }
            w
        })
    }
    let b = big_endian;
    match dtype {
        SonarDtype::U8 => Samples::U8(data.to_vec()),
        SonarDtype::U16 => Samples::U16(words::<2>(data, b).map(u16::from_le_bytes).collect()),
        SonarDtype::I8 => Samples::F32(data.iter().map(|&v| f32::from(v as i8)).collect()),
        SonarDtype::I16 => Samples::F32(
            words::<2>(data, b)
                .map(|w| f32::from(i16::from_le_bytes(w)))
                .collect(),
        ),
        SonarDtype::U32 => Samples::F32(
            words::<4>(data, b)
                .map(|w| u32::from_le_bytes(w) as f32)
                .collect(),
        ),
        SonarDtype::I32 => Samples::F32(
            words::<4>(data, b)
                .map(|w| i32::from_le_bytes(w) as f32)
                .collect(),
        ),
        SonarDtype::U64 => Samples::F32(
            words::<8>(data, b)
                .map(|w| u64::from_le_bytes(w) as f32)
                .collect(),
        ),
        SonarDtype::I64 => Samples::F32(
            words::<8>(data, b)
                .map(|w| i64::from_le_bytes(w) as f32)
                .collect(),
        ),
        SonarDtype::F32 => Samples::F32(words::<4>(data, b).map(f32::from_le_bytes).collect()),
        SonarDtype::F64 => Samples::F32(
            words::<8>(data, b)
                .map(|w| f64::from_le_bytes(w) as f32)
                .collect(),
        ),
    }
}

/// Bytes per pixel and channels of the `sensor_msgs/Image` encodings seamap reads.
fn image_layout(encoding: &str) -> Option<(usize, &'static str)> {
    Some(match encoding {
        "rgb8" => (3, "rgb"),
        "bgr8" => (3, "bgr"),
        "rgba8" => (4, "rgb"),
        "bgra8" => (4, "bgr"),
        "mono8" | "8UC1" => (1, "grey"),
        "mono16" | "16UC1" => (2, "label"),
        "32SC1" => (4, "label"),
        _ => return None,
    })
}

/// The rows of a raw image, each `width × bytes per pixel` long, `step` apart.
fn rows(m: &msg::Image, bpp: usize) -> Result<impl Iterator<Item = &[u8]>, CdrError> {
    let row = m.width as usize * bpp; // u32 × 4 fits a 64-bit usize
    let step = m.step as usize;
    if m.width == 0 || m.height == 0 {
        return Err(CdrError::new(
            "width",
            format_args!("the image is {} × {}", m.width, m.height),
        ));
    }
    if step < row {
        return Err(CdrError::new(
            "step",
            format_args!("is {step} bytes, less than width × {bpp} = {row}"),
        ));
    }
    let need = step * (m.height as usize - 1) + row;
    if m.data.len() < need {
        return Err(CdrError::new(
            "data",
            format_args!(
                "has {} bytes, expected {} rows of step {step} = {}",
                m.data.len(),
                m.height,
                step * m.height as usize
            ),
        ));
    }
    Ok((0..m.height as usize).map(move |y| &m.data[y * step..y * step + row]))
}

fn unsupported_encoding(encoding: &str, wanted: &str) -> CdrError {
    CdrError::new(
        "encoding",
        format_args!(
            "{encoding:?} is not a {wanted} encoding seamap reads (rgb8, bgr8, rgba8, bgra8, mono8 for images; mono16, 16UC1, 32SC1 for label masks)"
        ),
    )
}

/// A raw colour (or grey) camera image as 8-bit RGB.
pub fn rgb_image(m: &msg::Image) -> Result<RgbImage, CdrError> {
    let Some((bpp, channels)) = image_layout(&m.encoding).filter(|(_, c)| *c != "label") else {
        return Err(unsupported_encoding(&m.encoding, "colour"));
    };
    // Rows first: they check the sizes against the data before anything is reserved.
    let rows = rows(m, bpp)?;
    let mut rgb = Vec::with_capacity(m.width as usize * m.height as usize * 3);
    for row in rows {
        for p in row.chunks_exact(bpp) {
            match channels {
                "rgb" => rgb.extend_from_slice(&p[..3]),
                "bgr" => rgb.extend_from_slice(&[p[2], p[1], p[0]]),
                _ => rgb.extend_from_slice(&[p[0], p[0], p[0]]),
            }
        }
    }
    RgbImage::new(m.width, m.height, rgb).map_err(|e| CdrError::new("data", e.reason))
}

/// A raw image of instance labels (0 background, k ≥ 1 instance k): `mono16` / `16UC1`
/// or `32SC1` with every value in 0..=65535.
pub fn label_image(m: &msg::Image) -> Result<LabelImage, CdrError> {
    let Some((bpp, "label")) = image_layout(&m.encoding) else {
        return Err(unsupported_encoding(&m.encoding, "label mask"));
    };
    let big = m.is_bigendian != 0;
    let rows = rows(m, bpp)?;
    let mut labels = Vec::with_capacity(m.width as usize * m.height as usize);
    for (y, row) in rows.enumerate() {
        for (x, p) in row.chunks_exact(bpp).enumerate() {
            let label = if bpp == 2 {
                let w = [p[0], p[1]];
                if big {
                    u16::from_be_bytes(w)
                } else {
                    u16::from_le_bytes(w)
                }
            } else {
                let w = [p[0], p[1], p[2], p[3]];
                let v = if big {
                    i32::from_be_bytes(w)
                } else {
                    i32::from_le_bytes(w)
                };
                u16::try_from(v).map_err(|_| {
                    CdrError::new(
                        "data",
                        format_args!("label {v} at pixel ({x}, {y}) is outside 0..=65535"),
                    )
                })?
            };
            labels.push(label);
        }
    }
    LabelImage::new(m.width, m.height, labels).map_err(|e| CdrError::new("data", e.reason))
}

/// A compressed camera image (`format` naming jpeg or png) as 8-bit RGB; one whose header
/// says more than `max_pixels` is refused before it is decoded.
pub fn compressed_rgb_image(m: &msg::CompressedImage, max_pixels: usize) -> Result<RgbImage, CdrError> {
    use seamap_core::formats::{jpeg_image, png_image};
    // image_transport writes e.g. "rgb8; jpeg compressed bgr8": the codec is named last.
    let format = m.format.to_ascii_lowercase();
    let codec = format.rsplit(';').next().unwrap_or_default();
    if codec.contains("jpeg") || codec.contains("jpg") {
        jpeg_image::read(m.data.as_slice(), max_pixels)
            .map_err(|e| CdrError::new("data", format_args!("not a JPEG image: {e}")))
    } else if codec.contains("png") {
        png_image::read(std::io::Cursor::new(&m.data), max_pixels)
            .map_err(|e| CdrError::new("data", format_args!("not a PNG image: {e}")))
    } else {
        Err(CdrError::new(
            "format",
            format_args!("{:?} names no codec seamap reads (jpeg or png)", m.format),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, ProjectedSonarImage, SonarImageData, Time, Vector3};

    fn ping(dtype: SonarDtype, data: Vec<u8>) -> ProjectedSonarImage {
        ProjectedSonarImage {
            header: Header {
                stamp: Time {
                    sec: 3,
                    nanosec: 250_000_000,
                },
                frame_id: "sonar".into(),
            },
            beam_directions: [-0.5f64, 0.0, 0.5]
                .iter()
                .map(|b: &f64| Vector3 {
                    x: 0.0,
                    y: -b.sin(),
                    z: b.cos(),
                })
                .collect(),
            ranges: vec![0.5, 0.6, 0.7, 0.8],
            image: SonarImageData {
                is_bigendian: false,
                dtype: dtype.code(),
                beam_count: 3,
                data,
            },
            ..Default::default()
        }
    }

    #[test]
    fn bearings_ranges_and_samples_follow_the_message() {
        let values: Vec<f32> = (0..12).map(|k| k as f32 * 1.5).collect();
        let data = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let p = sonar_ping(&ping(SonarDtype::F32, data)).unwrap();
        assert_eq!(p.stamp(), 3.25);
        assert!((p.bearings()[0] + 0.5).abs() < 1e-12 && (p.bearings()[2] - 0.5).abs() < 1e-12);
        assert!(matches!(p.range_axis(), RangeAxis::Explicit(_)));
        assert!((p.range_of_bin(3) - 0.8).abs() < 1e-6);
        // Range-major: (range 2, beam 1) is element 7.
        assert_eq!(p.intensity(2, 1), 10.5);
        let u16s: Vec<u8> = (0..12u16).flat_map(|v| (v * 300).to_be_bytes()).collect();
        let mut m = ping(SonarDtype::U16, u16s);
        m.image.is_bigendian = true;
        assert_eq!(sonar_ping(&m).unwrap().intensity(1, 2), 1500.0);
    }

    #[test]
    fn a_bad_ping_names_its_field() {
        let e = sonar_ping(&ping(SonarDtype::U8, vec![0; 11])).unwrap_err();
        assert_eq!(e.field, "image.data");
        let mut m = ping(SonarDtype::U8, vec![0; 12]);
        m.image.dtype = 12;
        assert_eq!(sonar_ping(&m).unwrap_err().field, "image.dtype");
        m.image.dtype = 0;
        m.image.beam_count = 4;
        assert_eq!(sonar_ping(&m).unwrap_err().field, "image.beam_count");
        m.image.beam_count = 3;
        m.ranges[2] = 0.55;
        assert_eq!(sonar_ping(&m).unwrap_err().field, "ranges[2]");
    }

    #[test]
    fn the_sonar_frames_agree_on_a_beam() {
        // A beam 0.3 rad to the left: in the ROS frame (x up, y right, z forward).
        let d = nalgebra::Vector3::new(0.0, -(0.3f64).sin(), (0.3f64).cos());
        let in_seamap = ros_sonar_to_seamap_sonar().inverse_transform_vector(&d);
        assert!((in_seamap.y.atan2(in_seamap.x) - 0.3).abs() < 1e-12);
        assert!(in_seamap.z.abs() < 1e-12);
        let up = ros_sonar_to_seamap_sonar().inverse_transform_vector(&nalgebra::Vector3::x());
        assert!((up.z - 1.0).abs() < 1e-12, "ROS x (up) is seamap z");
    }

    #[test]
    fn images_and_masks_respect_step_and_byte_order() {
        let image = msg::Image {
            height: 2,
            width: 2,
            encoding: "bgr8".into(),
            step: 8, // two padding bytes per row
            data: vec![1, 2, 3, 4, 5, 6, 0, 0, 7, 8, 9, 10, 11, 12, 0, 0],
            ..Default::default()
        };
        assert_eq!(rgb_image(&image).unwrap().pixel(1, 1), [12, 11, 10]);
        let mask = msg::Image {
            height: 1,
            width: 2,
            encoding: "32SC1".into(),
            step: 8,
            data: [5i32, 70000].iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        };
        assert!(label_image(&mask).unwrap_err().problem.contains("70000"));
        let mask = msg::Image {
            encoding: "mono16".into(),
            is_bigendian: 1,
            step: 4,
            data: vec![0, 1, 0, 2],
            ..mask
        };
        assert_eq!(label_image(&mask).unwrap().labels(), &[1, 2]);
        assert_eq!(rgb_image(&mask).unwrap_err().field, "encoding");
        let compressed = msg::CompressedImage {
            format: "tiff".into(),
            ..Default::default()
        };
        assert_eq!(
            compressed_rgb_image(&compressed, seamap_core::sensors::MAX_IMAGE_PIXELS)
                .unwrap_err()
                .field,
            "format"
        );
    }
}
