//! An occupancy grid as Nav2's map server reads one: a PGM (or PNG) image and its YAML.
//! Trinary: an occupied cell is black (0), a free one white (254), an unknown one grey
//! (205), rows from the top (the grid's highest y) down. The YAML's thresholds read these
//! back exactly: `occupied_thresh: 0.65`, `free_thresh: 0.196` (grey's darkness is
//! 1 − 205/255 = 0.196, not below it, so unknown stays unknown).

use std::io::{self, Write};

use crate::formats::png_image::{self, PngError};
use crate::mapping::{CellClass, OccupancyGrid};

/// The grid's pixels, row by row from the top.
fn pixels(grid: &OccupancyGrid) -> Vec<u8> {
    let width = grid.width as usize;
    let mut out = Vec::with_capacity(grid.classes.len());
    for row in grid.classes.chunks(width.max(1)).rev() {
        out.extend(row.iter().map(|class| match class {
            CellClass::Occupied => 0u8,
            CellClass::Free => 254,
            CellClass::Unknown => 205,
        }));
    }
    out
}

/// Writes the grid as a binary PGM (P5).
pub fn write_pgm(out: &mut impl Write, grid: &OccupancyGrid) -> io::Result<()> {
    write!(
        out,
        "P5\n# seamap occupancy grid, {} m cells\n{} {}\n255\n",
        grid.resolution, grid.width, grid.height
    )?;
    out.write_all(&pixels(grid))
}

/// Writes the grid as an 8-bit grey PNG, the same pixels.
pub fn write_png(out: impl Write, grid: &OccupancyGrid) -> Result<(), PngError> {
    png_image::write_grey(out, grid.width, grid.height, &pixels(grid))
}

/// The map server's YAML for the grid's image file `image` (a name beside the YAML).
pub fn yaml(grid: &OccupancyGrid, image: &str) -> String {
    format!(
        "image: {image}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        grid.resolution, grid.origin[0], grid.origin[1]
    )
}
