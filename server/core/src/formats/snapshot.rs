//! seamap's own map snapshot: a versioned binary image of a map's raw cells that restores
//! it exactly (for persistence and tests).
//!
//! Layout, little-endian: `"SMAP"`, u32 format version (1), u8 backend (0 GP, 1 log-odds),
//! u64 map version, the parameters (GP: 13 f64 then u32 block depth, u8 prior rule, u8
//! uniform-noise flag; log-odds: 7 f64), u64 cell count, then per cell i32 x, y, z and the
//! cell (GP: f32 η, Λ; log-odds: f32).

use std::io::{self, Read, Write};

use crate::mapping::{GpParams, LogOddsParams, MapSnapshot, PriorRule, VoxelKey};

const MAGIC: &[u8; 4] = b"SMAP";
const FORMAT_VERSION: u32 = 1;

/// Why a snapshot could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// Reading failed or the data ended early.
    #[error("map snapshot: {0}")]
    Io(#[from] io::Error),
    /// Not a snapshot, or of an unknown version or backend.
    #[error("map snapshot: {0}")]
    Format(String),
}

/// Writes a snapshot.
pub fn write(out: &mut impl Write, snapshot: &MapSnapshot) -> io::Result<()> {
    out.write_all(MAGIC)?;
    out.write_all(&FORMAT_VERSION.to_le_bytes())?;
    let f =
        |out: &mut dyn Write, values: &[f64]| values.iter().try_for_each(|v| out.write_all(&v.to_le_bytes()));
    let key = |out: &mut dyn Write, k: &VoxelKey| {
        [k.x, k.y, k.z]
            .iter()
            .try_for_each(|v| out.write_all(&v.to_le_bytes()))
    };
    match snapshot {
        MapSnapshot::Gp {
            params: p,
            version,
            cells,
        } => {
            out.write_all(&[0])?;
            out.write_all(&version.to_le_bytes())?;
            f(
                out,
                &[
                    p.resolution,
                    p.sf2,
                    p.ell,
                    p.free_resolution,
                    p.min_var,
                    p.gamma,
                    p.free_thresh,
                    p.occupied_thresh,
                    p.max_range,
                    p.max_var,
                    p.max_known_var,
                    p.uniform_noise.unwrap_or(0.0),
                    0.0,
                ],
            )?;
            out.write_all(&p.block_depth.to_le_bytes())?;
            out.write_all(&[match p.prior_rule {
                PriorRule::Reference => 0,
                PriorRule::Exact => 1,
            }])?;
            out.write_all(&[u8::from(p.uniform_noise.is_some())])?;
            out.write_all(&(cells.len() as u64).to_le_bytes())?;
            for (k, eta, lambda) in cells {
                key(out, k)?;
                out.write_all(&eta.to_le_bytes())?;
                out.write_all(&lambda.to_le_bytes())?;
            }
        }
        MapSnapshot::LogOdds {
            params: p,
            version,
            cells,
        } => {
            out.write_all(&[1])?;
            out.write_all(&version.to_le_bytes())?;
            f(
                out,
                &[
                    p.resolution,
                    p.prob_hit,
                    p.prob_miss,
                    p.clamp_min,
                    p.clamp_max,
                    p.occupied_thresh,
                    p.max_range,
                ],
            )?;
            out.write_all(&(cells.len() as u64).to_le_bytes())?;
            for (k, l) in cells {
                key(out, k)?;
                out.write_all(&l.to_le_bytes())?;
            }
        }
    }
    Ok(())
}

fn bytes<const N: usize>(input: &mut impl Read) -> io::Result<[u8; N]> {
    let mut b = [0u8; N];
    input.read_exact(&mut b)?;
    Ok(b)
}

fn f64s<const N: usize>(input: &mut impl Read) -> io::Result<[f64; N]> {
    let mut v = [0.0; N];
    for x in &mut v {
        *x = f64::from_le_bytes(bytes(input)?);
    }
    Ok(v)
}

fn key(input: &mut impl Read) -> io::Result<VoxelKey> {
    Ok(VoxelKey::new(
        i32::from_le_bytes(bytes(input)?),
        i32::from_le_bytes(bytes(input)?),
        i32::from_le_bytes(bytes(input)?),
    ))
}

/// Reads a snapshot (restore the map with [`MapSnapshot::restore`], which validates it).
pub fn read(input: &mut impl Read) -> Result<MapSnapshot, SnapshotError> {
    if &bytes::<4>(input)? != MAGIC {
        return Err(SnapshotError::Format(
            "not a seamap snapshot (no \"SMAP\" magic)".into(),
        ));
    }
    let format = u32::from_le_bytes(bytes(input)?);
    if format != FORMAT_VERSION {
        return Err(SnapshotError::Format(format!(
            "format version {format}, this build reads {FORMAT_VERSION}"
        )));
    }
    let backend = bytes::<1>(input)?[0];
    let version = u64::from_le_bytes(bytes(input)?);
    match backend {
        0 => {
            let [
                resolution,
                sf2,
                ell,
                free_resolution,
                min_var,
                gamma,
                free_thresh,
                occupied_thresh,
                max_range,
                max_var,
                max_known_var,
                noise,
                _,
            ] = f64s::<13>(input)?;
            let block_depth = u32::from_le_bytes(bytes(input)?);
            let prior_rule = match bytes::<1>(input)?[0] {
                0 => PriorRule::Reference,
                1 => PriorRule::Exact,
                other => return Err(SnapshotError::Format(format!("unknown prior rule {other}"))),
            };
            let uniform_noise = (bytes::<1>(input)?[0] == 1).then_some(noise);
            let params = GpParams {
                resolution,
                block_depth,
                sf2,
                ell,
                free_resolution,
                min_var,
                gamma,
                free_thresh,
                occupied_thresh,
                max_range,
                max_var,
                max_known_var,
                prior_rule,
                uniform_noise,
            };
            let n = u64::from_le_bytes(bytes(input)?);
            let mut cells = Vec::with_capacity(n.min(1 << 24) as usize);
            for _ in 0..n {
                let k = key(input)?;
                cells.push((
                    k,
                    f32::from_le_bytes(bytes(input)?),
                    f32::from_le_bytes(bytes(input)?),
                ));
            }
            Ok(MapSnapshot::Gp {
                params,
                version,
                cells,
            })
        }
        1 => {
            let [
                resolution,
                prob_hit,
                prob_miss,
                clamp_min,
                clamp_max,
                occupied_thresh,
                max_range,
            ] = f64s::<7>(input)?;
            let params = LogOddsParams {
                resolution,
                prob_hit,
                prob_miss,
                clamp_min,
                clamp_max,
                occupied_thresh,
                max_range,
            };
            let n = u64::from_le_bytes(bytes(input)?);
            let mut cells = Vec::with_capacity(n.min(1 << 24) as usize);
            for _ in 0..n {
                let k = key(input)?;
                cells.push((k, f32::from_le_bytes(bytes(input)?)));
            }
            Ok(MapSnapshot::LogOdds {
                params,
                version,
                cells,
            })
        }
        other => Err(SnapshotError::Format(format!("unknown backend {other}"))),
    }
}
