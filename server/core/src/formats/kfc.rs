//! KFC1: fused keyframes for external mappers (`shared/design/FORMATS.md`).
//!
//! Little-endian, unpadded: `"KFC1"`, u32 keyframe count; per keyframe f64 stamp (s), f32
//! origin x, y, z (sensor origin, map frame), u32 N, then N × {f32 x, y, z, noise_var}.
//! Point sources are not stored; readers get every point with its noise.

use std::io::{self, Read, Write};

use crate::fusion::FusedCloud;
use crate::geometry::Point;

const MAGIC: &[u8; 4] = b"KFC1";

/// One keyframe as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct Keyframe {
    /// Seconds.
    pub stamp: f64,
    /// Sensor origin, map frame, metres.
    pub origin: [f32; 3],
    /// `[x, y, z, noise_var]` per point, map frame.
    pub points: Vec<[f32; 4]>,
}

impl Keyframe {
    /// A scan as a keyframe at `stamp` seconds (f32, as the format stores).
    pub fn from_scan(stamp: f64, scan: &crate::mapping::Scan) -> Self {
        let f = |p: &Point| [p.x as f32, p.y as f32, p.z as f32];
        Self {
            stamp,
            origin: f(&scan.origin),
            points: scan
                .points
                .iter()
                .map(|p| {
                    let [x, y, z] = f(&p.position);
                    [x, y, z, p.noise_var as f32]
                })
                .collect(),
        }
    }
}

impl From<&FusedCloud> for Keyframe {
    fn from(cloud: &FusedCloud) -> Self {
        Self::from_scan(cloud.stamp, &crate::mapping::Scan::from(cloud))
    }
}

impl From<&Keyframe> for crate::mapping::Scan {
    fn from(k: &Keyframe) -> Self {
        let p = |v: [f32; 3]| Point::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
        Self {
            origin: p(k.origin),
            points: k
                .points
                .iter()
                .map(|&[x, y, z, n]| crate::mapping::ScanPoint {
                    position: p([x, y, z]),
                    noise_var: f64::from(n),
                })
                .collect(),
        }
    }
}

/// Why a KFC1 file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum KfcError {
    /// Reading failed or the file ended early.
    #[error("KFC1: {0}")]
    Io(#[from] io::Error),
    /// The file does not start with `KFC1`.
    #[error("KFC1: bad magic {0:?}, expected \"KFC1\"")]
    Magic([u8; 4]),
    /// A value is not finite or a count is implausible.
    #[error("KFC1: keyframe {keyframe}: {reason}")]
    Invalid {
        /// Index of the keyframe.
        keyframe: usize,
        /// What is wrong.
        reason: String,
    },
}

/// Writes keyframes as a KFC1 file.
pub fn write(out: &mut impl Write, keyframes: &[Keyframe]) -> io::Result<()> {
    out.write_all(MAGIC)?;
    let count =
        u32::try_from(keyframes.len()).map_err(|_| io::Error::other("more than u32::MAX keyframes"))?;
    out.write_all(&count.to_le_bytes())?;
    for k in keyframes {
        out.write_all(&k.stamp.to_le_bytes())?;
        for v in k.origin {
            out.write_all(&v.to_le_bytes())?;
        }
        let n = u32::try_from(k.points.len()).map_err(|_| io::Error::other("more than u32::MAX points"))?;
        out.write_all(&n.to_le_bytes())?;
        for p in &k.points {
            for v in p {
                out.write_all(&v.to_le_bytes())?;
            }
        }
    }
    Ok(())
}

/// Reads a whole KFC1 file, checking that every value is finite and every noise positive.
pub fn read(input: &mut impl Read) -> Result<Vec<Keyframe>, KfcError> {
    let mut magic = [0u8; 4];
    input.read_exact(&mut magic)?;
    if &magic != MAGIC {
        return Err(KfcError::Magic(magic));
    }
    let count = read_u32(input)? as usize;
    let mut keyframes = Vec::with_capacity(count.min(1 << 16));
    for keyframe in 0..count {
        let invalid = |reason: String| KfcError::Invalid { keyframe, reason };
        let mut b8 = [0u8; 8];
        input.read_exact(&mut b8)?;
        let stamp = f64::from_le_bytes(b8);
        let origin = [read_f32(input)?, read_f32(input)?, read_f32(input)?];
        if !stamp.is_finite() || origin.iter().any(|v| !v.is_finite()) {
            return Err(invalid("stamp or origin is not finite".into()));
        }
        let n = read_u32(input)? as usize;
        let mut points = Vec::with_capacity(n.min(1 << 20));
        for i in 0..n {
            let p = [
                read_f32(input)?,
                read_f32(input)?,
                read_f32(input)?,
                read_f32(input)?,
            ];
            if p.iter().any(|v| !v.is_finite()) || p[3] <= 0.0 {
                return Err(invalid(format!(
                    "point {i} is not finite or has noise_var ≤ 0: {p:?}"
                )));
            }
            points.push(p);
        }
        keyframes.push(Keyframe {
            stamp,
            origin,
            points,
        });
    }
    Ok(keyframes)
}

fn read_u32(input: &mut impl Read) -> io::Result<u32> {
    let mut b = [0u8; 4];
    input.read_exact(&mut b)?;
    Ok(u32::from_le_bytes(b))
}

fn read_f32(input: &mut impl Read) -> io::Result<f32> {
    let mut b = [0u8; 4];
    input.read_exact(&mut b)?;
    Ok(f32::from_le_bytes(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<Keyframe> {
        vec![
            Keyframe {
                stamp: 1.5,
                origin: [0.0, 1.0, 2.0],
                points: vec![[1.0, 2.0, 3.0, 0.05], [4.0, 5.0, 6.0, 2.0]],
            },
            Keyframe {
                stamp: 2.0,
                origin: [0.5, 1.0, 2.0],
                points: vec![],
            },
        ]
    }

    #[test]
    fn round_trips_with_the_documented_layout() {
        let mut bytes = Vec::new();
        write(&mut bytes, &sample()).unwrap();
        // 4 + 4, then (8 + 12 + 4 + 2 × 16) + (8 + 12 + 4).
        assert_eq!(bytes.len(), 8 + 56 + 24);
        assert_eq!(&bytes[..8], b"KFC1\x02\x00\x00\x00");
        assert_eq!(read(&mut bytes.as_slice()).unwrap(), sample());
    }

    #[test]
    fn refuses_bad_files() {
        assert!(matches!(read(&mut &b"KFC2\0\0\0\0"[..]), Err(KfcError::Magic(_))));
        let mut bytes = Vec::new();
        write(&mut bytes, &sample()).unwrap();
        assert!(matches!(
            read(&mut &bytes[..bytes.len() - 1]),
            Err(KfcError::Io(_))
        ));
        let mut bad = sample();
        bad[0].points[1][3] = 0.0;
        let mut bytes = Vec::new();
        write(&mut bytes, &bad).unwrap();
        assert!(matches!(
            read(&mut bytes.as_slice()),
            Err(KfcError::Invalid { keyframe: 0, .. })
        ));
    }
}
