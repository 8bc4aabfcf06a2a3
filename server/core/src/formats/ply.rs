//! PLY (binary little-endian) point clouds of voxel centres, for Open3D, CloudCompare and
//! MeshLab: `x y z` (float, metres, map frame), `probability` (float), `state` (uchar:
//! 0 free, 1 occupied, 2 unknown) and `red green blue` coloured by height with OctoMap's
//! HSV height map.

use std::io::{self, Write};

use crate::mapping::{VoxelEstimate, VoxelGrid, VoxelKey, VoxelState};

/// The state byte of PLY and PCD exports.
pub fn state_code(state: VoxelState) -> u8 {
    match state {
        VoxelState::Free => 0,
        VoxelState::Occupied => 1,
        VoxelState::Unknown => 2,
    }
}

/// OctoMap's height colour (octovis): hue `0.8 (1 − t)` for `t` the height's fraction of
/// the z range, full saturation and value.
pub fn height_colour(z: f64, min_z: f64, max_z: f64) -> [u8; 3] {
    let t = if max_z > min_z {
        ((z - min_z) / (max_z - min_z)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let h = (1.0 - t) * 0.8 * 6.0;
    let i = h.floor() as i32;
    let mut f = h - f64::from(i);
    if i % 2 == 0 {
        f = 1.0 - f;
    }
    let n = 1.0 - f;
    let (r, g, b) = match i {
        0 | 6 => (1.0, n, 0.0),
        1 => (n, 1.0, 0.0),
        2 => (0.0, 1.0, n),
        3 => (0.0, n, 1.0),
        4 => (n, 0.0, 1.0),
        _ => (1.0, 0.0, n),
    };
    [r, g, b].map(|c: f64| (c * 255.0).round() as u8)
}

/// What PLY and PCD write of a voxel: centre and probability as f32, state, height colour.
pub(crate) struct VoxelRecord {
    pub values: [f32; 4],
    pub state: u8,
    pub colour: [u8; 3],
}

/// The records of some voxels, coloured over their own z range.
pub(crate) fn records<'a>(
    grid: &'a VoxelGrid,
    voxels: &'a [(VoxelKey, VoxelEstimate)],
) -> impl Iterator<Item = VoxelRecord> + 'a {
    let (lo, hi) = voxels
        .iter()
        .map(|(k, _)| grid.key_to_pos(*k).z)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| {
            (lo.min(z), hi.max(z))
        });
    voxels.iter().map(move |(key, e)| {
        let c = grid.key_to_pos(*key);
        VoxelRecord {
            values: [c.x as f32, c.y as f32, c.z as f32, e.probability as f32],
            state: state_code(e.state),
            colour: height_colour(c.z, lo, hi),
        }
    })
}

/// Writes voxels as a binary PLY.
pub fn write(out: &mut impl Write, grid: &VoxelGrid, voxels: &[(VoxelKey, VoxelEstimate)]) -> io::Result<()> {
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment seamap occupancy map, voxel size {} m\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nproperty float probability\nproperty uchar state\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        grid.resolution(),
        voxels.len()
    )?;
    for r in records(grid, voxels) {
        for v in r.values {
            out.write_all(&v.to_le_bytes())?;
        }
        out.write_all(&[r.state])?;
        out.write_all(&r.colour)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn height_colours_run_from_red_at_the_top_to_magenta_at_the_bottom() {
        assert_eq!(height_colour(1.0, 0.0, 1.0), [255, 0, 0]);
        assert_eq!(height_colour(0.0, 0.0, 1.0), [204, 0, 255]);
        assert_eq!(height_colour(0.5, 0.0, 1.0), [0, 255, 102]);
    }
}
