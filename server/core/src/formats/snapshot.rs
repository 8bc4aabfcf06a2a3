//! seamap's own map snapshot: a versioned binary image of a map's raw cells that restores
//! it exactly (for persistence and tests).
//!
//! Layout, little-endian: `"SMAP"`, u32 format version (2), u8 backend (0 GP, 1 log-odds),
//! u64 map version, the parameters (GP: 13 f64 then u32 block depth, u8 prior rule, u8
//! uniform-noise flag; log-odds: 7 f64), u64 cell count, then per cell i32 x, y, z and the
//! cell (GP: f64 η, f64 Σ(1/σ² − c), u32 terms; log-odds: u32 hits, u32 misses).
//!
//! Version 1 (before maps could take keyframes out) stored GP cells as f32 η, Λ and
//! log-odds cells as one clamped f32; it is still read: a GP cell becomes one term with
//! those sums, a log-odds cell the whole number of hits (or misses) nearest its value.
//! Such a map answers as before, but what it held before the upgrade cannot be taken out
//! exactly.

use std::io::{self, Read, Write};

use crate::mapping::{BcmCell, GpParams, LogOddsCounts, LogOddsParams, MapSnapshot, PriorRule, VoxelKey};

const MAGIC: &[u8; 4] = b"SMAP";
const FORMAT_VERSION: u32 = 2;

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
            for (k, cell) in cells {
                key(out, k)?;
                out.write_all(&cell.eta.to_le_bytes())?;
                out.write_all(&cell.lambda_sum.to_le_bytes())?;
                out.write_all(&cell.terms.to_le_bytes())?;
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
            for (k, counts) in cells {
                key(out, k)?;
                out.write_all(&counts.hits.to_le_bytes())?;
                out.write_all(&counts.misses.to_le_bytes())?;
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
    if !(1..=FORMAT_VERSION).contains(&format) {
        return Err(SnapshotError::Format(format!(
            "format version {format}, this build reads 1 to {FORMAT_VERSION}"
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
                let cell = if format == 1 {
                    let eta = f32::from_le_bytes(bytes(input)?);
                    let lambda = f32::from_le_bytes(bytes(input)?);
                    BcmCell {
                        eta: f64::from(eta),
                        lambda_sum: f64::from(lambda) - 1.0 / params.max_var,
                        terms: 1,
                    }
                } else {
                    BcmCell {
                        eta: f64::from_le_bytes(bytes(input)?),
                        lambda_sum: f64::from_le_bytes(bytes(input)?),
                        terms: u32::from_le_bytes(bytes(input)?),
                    }
                };
                cells.push((k, cell));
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
            let logit = |p: f64| (p / (1.0 - p)).ln();
            for _ in 0..n {
                let k = key(input)?;
                let counts = if format == 1 {
                    let l = f64::from(f32::from_le_bytes(bytes(input)?));
                    let (unit, hits) = if l >= 0.0 {
                        (logit(prob_hit), true)
                    } else {
                        (logit(prob_miss), false)
                    };
                    let n = ((l / unit).round() as u32).max(1);
                    if hits {
                        LogOddsCounts { hits: n, misses: 0 }
                    } else {
                        LogOddsCounts { hits: 0, misses: n }
                    }
                } else {
                    LogOddsCounts {
                        hits: u32::from_le_bytes(bytes(input)?),
                        misses: u32::from_le_bytes(bytes(input)?),
                    }
                };
                cells.push((k, counts));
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
