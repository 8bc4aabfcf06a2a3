//! PCD v0.7 (binary) point clouds of voxel centres for PCL: fields `x y z probability`
//! (F, 4 bytes) and `state` (U, 1 byte: 0 free, 1 occupied, 2 unknown), and `rgb` packed
//! as PCL's float-typed `0x00RRGGBB`.

use std::io::{self, Write};

use crate::formats::ply::records;
use crate::mapping::{VoxelEstimate, VoxelGrid, VoxelKey};

/// Writes voxels as a binary PCD.
pub fn write(out: &mut impl Write, grid: &VoxelGrid, voxels: &[(VoxelKey, VoxelEstimate)]) -> io::Result<()> {
    let n = voxels.len();
    write!(
        out,
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z probability state rgb\n\
         SIZE 4 4 4 4 1 4\nTYPE F F F F U F\nCOUNT 1 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )?;
    for r in records(grid, voxels) {
        for v in r.values {
            out.write_all(&v.to_le_bytes())?;
        }
        out.write_all(&[r.state])?;
        let [red, green, blue] = r.colour;
        out.write_all(&(u32::from(red) << 16 | u32::from(green) << 8 | u32::from(blue)).to_le_bytes())?;
    }
    Ok(())
}
