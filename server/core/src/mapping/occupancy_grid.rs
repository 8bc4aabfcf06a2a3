//! A 2-D occupancy grid of a depth band, as planners in a plane read one (Nav2's map
//! server, `nav_msgs/OccupancyGrid`): each cell is a column of the band `z_min..=z_max`
//! (voxel centres), `k × k` voxels wide for a cell `k` voxels across, and holds the highest
//! occupancy probability of the column's observed voxels as 0–100, or −1 where the column
//! has no observed voxel. Cells are laid out row-major from the lower-left (x along a row,
//! rows of increasing y), the grid's origin the lower-left cell's outer corner, map frame.
//! Alongside each cell, its trinary class (occupied if any voxel of the column is
//! occupied, free if every observed one is free) for the map-server image.

use crate::error::FieldError;
use crate::mapping::{OccupancyMap, VoxelState};

const WHAT: &str = "occupancy grid";

/// Cells in one grid at most (a 4096 × 4096 image).
pub const MAX_CELLS: u64 = 1 << 24;

/// What grid to make.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridRequest {
    /// The band's lowest voxel centre, metres (map frame).
    pub z_min: f64,
    /// Its highest, metres.
    pub z_max: f64,
    /// A cell's edge, metres: the map's resolution or a whole multiple of it (`None`: the
    /// map's).
    pub resolution: Option<f64>,
    /// The area, `[x_min, y_min, x_max, y_max]` metres, the cells covering it (`None`:
    /// the observed voxels' extent in the band).
    pub area: Option<[f64; 4]>,
}

/// A cell's trinary class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellClass {
    /// A voxel of the column is occupied.
    Occupied,
    /// Every observed voxel of the column is free.
    Free,
    /// No observed voxel, or none confidently either.
    Unknown,
}

/// A 2-D occupancy grid.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// A cell's edge, metres.
    pub resolution: f64,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// The lower-left cell's outer corner `(x, y)`, metres, map frame.
    pub origin: [f64; 2],
    /// The band, metres: the lowest and highest voxel centre taken.
    pub z_range: [f64; 2],
    /// Row-major from the lower-left: 0–100, −1 unknown.
    pub data: Vec<i8>,
    /// Each cell's class, in the same order.
    pub classes: Vec<CellClass>,
}

impl OccupancyGrid {
    /// The cell `(column, row)` containing `(x, y)`, if it is in the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(u32, u32)> {
        let c = ((x - self.origin[0]) / self.resolution).floor();
        let r = ((y - self.origin[1]) / self.resolution).floor();
        let inside = c >= 0.0 && r >= 0.0 && c < f64::from(self.width) && r < f64::from(self.height);
        inside.then_some((c as u32, r as u32))
    }

    /// The value of cell `(column, row)`.
    pub fn value(&self, column: u32, row: u32) -> i8 {
        self.data[row as usize * self.width as usize + column as usize]
    }
}

/// The occupancy grid of `map` that `request` describes.
pub fn occupancy_grid(map: &dyn OccupancyMap, request: &GridRequest) -> Result<OccupancyGrid, FieldError> {
    let grid = map.grid();
    let voxel = grid.resolution();
    let finite = |field: &'static str, v: f64| {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(FieldError::new(WHAT, field, "must be finite"))
        }
    };
    let (z_min, z_max) = (finite("z_min", request.z_min)?, finite("z_max", request.z_max)?);
    if z_min > z_max {
        return Err(FieldError::new(WHAT, "z_max", "must not be below z_min"));
    }
    let scale = match request.resolution {
        None => 1,
        Some(r) => {
            let k = (finite("resolution", r)? / voxel).round();
            if !(1.0..=1024.0).contains(&k) || (k * voxel - r).abs() > 1e-9 * r.max(voxel) {
                return Err(FieldError::new(
                    WHAT,
                    "resolution",
                    format!(
                        "must be the map's resolution ({voxel} m) or a whole multiple of it, at most 1024 times"
                    ),
                ));
            }
            k as i32
        }
    };
    // Voxel rows whose centre `(k + 0.5) voxel` lies in the band.
    let kz_min = (z_min / voxel - 0.5).ceil();
    let kz_max = (z_max / voxel - 0.5).floor();
    let in_band = |z: i32| f64::from(z) >= kz_min && f64::from(z) <= kz_max;
    let cell = |k: i32| k.div_euclid(scale);

    let mut columns: Vec<(i32, i32, f64, VoxelState)> = map
        .known_voxels_unsorted()
        .filter(|(k, e)| e.observed && in_band(k.z))
        .map(|(k, e)| (cell(k.x), cell(k.y), e.probability, e.state))
        .collect();
    let edge = voxel * f64::from(scale);
    let (c0, r0, c1, r1) = match request.area {
        Some(area) => {
            let [x0, y0, x1, y1] = area;
            for (field, v) in [
                ("area.x_min", x0),
                ("area.y_min", y0),
                ("area.x_max", x1),
                ("area.y_max", y1),
            ] {
                finite(field, v)?;
            }
            if x1 < x0 || y1 < y0 {
                return Err(FieldError::new(
                    WHAT,
                    "area",
                    "its maximum must not be below its minimum",
                ));
            }
            let index = |v: f64, field: &'static str| {
                let i = (v / edge).floor();
                if i.abs() > f64::from(crate::mapping::keys::MAX_KEY) {
                    Err(FieldError::new(WHAT, field, "is outside the map's key range"))
                } else {
                    Ok(i as i32)
                }
            };
            (
                index(x0, "area.x_min")?,
                index(y0, "area.y_min")?,
                index(x1, "area.x_max")?,
                index(y1, "area.y_max")?,
            )
        }
        None if columns.is_empty() => {
            return Err(FieldError::new(
                WHAT,
                "area",
                "no observed voxel lies in the band, so the grid has no extent: give an area",
            ));
        }
        None => columns.iter().fold(
            (i32::MAX, i32::MAX, i32::MIN, i32::MIN),
            |(a, b, c, d), &(x, y, _, _)| (a.min(x), b.min(y), c.max(x), d.max(y)),
        ),
    };
    let width = u32::try_from(i64::from(c1) - i64::from(c0) + 1).unwrap_or(0);
    let height = u32::try_from(i64::from(r1) - i64::from(r0) + 1).unwrap_or(0);
    if u64::from(width) * u64::from(height) > MAX_CELLS {
        return Err(FieldError::new(
            WHAT,
            "area",
            format!(
                "{width} × {height} cells is more than {MAX_CELLS}: take a smaller area or coarser cells"
            ),
        ));
    }
    let mut highest = vec![-1.0f64; width as usize * height as usize];
    let mut classes = vec![None::<CellClass>; highest.len()];
    columns.retain(|&(x, y, _, _)| x >= c0 && x <= c1 && y >= r0 && y <= r1);
    for (x, y, probability, state) in columns {
        let i = (y - r0) as usize * width as usize + (x - c0) as usize;
        highest[i] = highest[i].max(probability);
        classes[i] = Some(match (classes[i], state) {
            (_, VoxelState::Occupied) | (Some(CellClass::Occupied), _) => CellClass::Occupied,
            (None | Some(CellClass::Free), VoxelState::Free) => CellClass::Free,
            _ => CellClass::Unknown,
        });
    }
    let data = highest
        .iter()
        .map(|&p| {
            if p < 0.0 {
                -1
            } else {
                (p * 100.0).round().clamp(0.0, 100.0) as i8
            }
        })
        .collect();
    Ok(OccupancyGrid {
        resolution: edge,
        width,
        height,
        origin: [f64::from(c0) * edge, f64::from(r0) * edge],
        z_range: [(kz_min + 0.5) * voxel, (kz_max + 0.5) * voxel],
        data,
        classes: classes
            .into_iter()
            .map(|c| c.unwrap_or(CellClass::Unknown))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::nav2_map;
    use crate::geometry::Point;
    use crate::mapping::{LogOddsMap, test_maps};

    /// A log-odds map at 0.1 m: rays from the voxel at the origin to a pole at
    /// (0.55, 0.35), z = 0.05, 0.15, 0.25.
    fn pole() -> LogOddsMap {
        test_maps::rays_from_origin([0.05, 0.15, 0.25].map(|z| Point::new(0.55, 0.35, z))).0
    }

    fn band(z_min: f64, z_max: f64) -> GridRequest {
        GridRequest {
            z_min,
            z_max,
            resolution: None,
            area: None,
        }
    }

    #[test]
    fn the_pole_is_at_its_cell_and_the_rays_are_free() {
        let map = pole();
        let grid = occupancy_grid(&map, &band(0.0, 0.3)).unwrap();
        assert_eq!(grid.resolution, 0.1);
        assert_eq!((grid.width, grid.height), (6, 4), "x 0..0.6, y 0..0.4");
        assert_eq!(grid.origin, [0.0, 0.0]);
        let (c, r) = grid.cell_of(0.55, 0.35).unwrap();
        assert_eq!((c, r), (5, 3));
        let i = (r * grid.width + c) as usize;
        assert_eq!(grid.classes[i], CellClass::Occupied);
        assert!(grid.value(c, r) >= 60, "{}", grid.value(c, r));
        let (c0, r0) = grid.cell_of(0.05, 0.05).unwrap();
        assert_eq!(grid.classes[(r0 * grid.width + c0) as usize], CellClass::Free);
        assert!(grid.value(c0, r0) < 50);
        // A corner the rays never crossed.
        assert_eq!(grid.value(5, 0), -1);
        assert_eq!(grid.classes[5], CellClass::Unknown);
        assert_eq!(grid.z_range, [0.05, 0.25]);
    }

    #[test]
    fn coarser_cells_take_the_highest_of_their_columns() {
        let map = pole();
        let grid = occupancy_grid(
            &map,
            &GridRequest {
                resolution: Some(0.2),
                area: Some([-0.4, -0.4, 1.0, 1.0]),
                ..band(0.0, 0.3)
            },
        )
        .unwrap();
        assert_eq!(grid.origin, [-0.4, -0.4]);
        assert_eq!((grid.width, grid.height), (8, 8));
        let fine = occupancy_grid(&map, &band(0.0, 0.3)).unwrap();
        let (c, r) = grid.cell_of(0.55, 0.35).unwrap();
        assert_eq!((c, r), (4, 3));
        let (fc, fr) = fine.cell_of(0.55, 0.35).unwrap();
        assert_eq!(grid.value(c, r), fine.value(fc, fr));
        assert_eq!(grid.value(0, 0), -1, "outside the observed area");
    }

    #[test]
    fn a_band_above_the_pole_has_nothing_and_bad_requests_are_named() {
        let map = pole();
        let above = occupancy_grid(&map, &band(1.0, 2.0)).unwrap_err();
        assert_eq!(above.field, "area");
        let empty = occupancy_grid(
            &map,
            &GridRequest {
                area: Some([0.0, 0.0, 0.3, 0.3]),
                ..band(1.0, 2.0)
            },
        )
        .unwrap();
        assert!(empty.data.iter().all(|&v| v == -1));
        let bad = |request: GridRequest| occupancy_grid(&map, &request).unwrap_err().field;
        assert_eq!(bad(band(0.3, 0.0)), "z_max");
        assert_eq!(bad(band(f64::NAN, 0.0)), "z_min");
        assert_eq!(
            bad(GridRequest {
                resolution: Some(0.15),
                ..band(0.0, 0.3)
            }),
            "resolution"
        );
        assert_eq!(
            bad(GridRequest {
                resolution: Some(0.05),
                ..band(0.0, 0.3)
            }),
            "resolution"
        );
        assert_eq!(
            bad(GridRequest {
                area: Some([0.0, 0.0, 1e3, 1e3]),
                ..band(0.0, 0.3)
            }),
            "area"
        );
    }

    #[test]
    fn the_map_server_image_has_the_highest_row_on_top() {
        let map = pole();
        let grid = occupancy_grid(&map, &band(0.0, 0.3)).unwrap();
        let mut pgm = Vec::new();
        nav2_map::write_pgm(&mut pgm, &grid).unwrap();
        let header_end = pgm.windows(4).position(|w| w == b"255\n").unwrap() + 4;
        let pixels = &pgm[header_end..];
        assert_eq!(pixels.len(), 24);
        // The pole, column 5 of row 3 (the top row).
        assert_eq!(pixels[5], 0);
        // The origin's cell, column 0 of row 0 (the bottom row).
        assert_eq!(pixels[3 * 6], 254);
        assert_eq!(pixels[3 * 6 + 5], 205);
        let yaml = nav2_map::yaml(&grid, "band.pgm");
        assert!(yaml.contains("origin: [0, 0, 0.0]"), "{yaml}");
        assert!(yaml.contains("resolution: 0.1\n"), "{yaml}");
    }
}
