//! A horizontal slice of the clearance field, as planners draw one (nvblox's distance
//! slice): the clearance at every voxel centre of the layer holding height `z`, over the
//! known voxels' horizontal extent.

use crate::error::FieldError;
use crate::geometry::Point;
use crate::mapping::{Clearance, MAX_CELLS, Obstacles, OccupancyMap, VoxelKey, map_stats};

const WHAT: &str = "clearance slice";

/// The slice's points, row by row (x fastest), each voxel centre with its clearance in
/// metres (`None`: beyond the field's reach).
#[derive(Debug, Clone, PartialEq)]
pub struct ClearanceSlice {
    /// Voxel centres and their clearances.
    pub points: Vec<(Point, Option<f64>)>,
    /// The field's reach, metres.
    pub max_distance: f64,
}

/// The slice through height `z` (metres, map frame) of the clearance to `obstacles`;
/// empty for an empty map. Refused for a `z` outside the map's keys, or a slice of more
/// than [`MAX_CELLS`] voxels.
pub fn clearance_slice(
    map: &dyn OccupancyMap,
    clearance: &Clearance,
    z: f64,
    obstacles: Obstacles,
) -> Result<ClearanceSlice, FieldError> {
    let max_distance = clearance.max_distance();
    let Some((low, high)) = map_stats(map).bounds else {
        return Ok(ClearanceSlice {
            points: Vec::new(),
            max_distance,
        });
    };
    let grid = map.grid();
    let edge = grid.resolution();
    let outside = || FieldError::new(WHAT, "z", format_args!("{z} m is outside the map's key range"));
    let layer = grid
        .pos_to_key(&Point::new(low.x, low.y, z))
        .ok_or_else(outside)?;
    // The bounds are voxel corners: the centres lie half a voxel inside.
    let first = grid
        .pos_to_key(&Point::new(low.x + edge / 2.0, low.y + edge / 2.0, z))
        .ok_or_else(outside)?;
    let last = grid
        .pos_to_key(&Point::new(high.x - edge / 2.0, high.y - edge / 2.0, z))
        .ok_or_else(outside)?;
    let (columns, rows) = (
        i64::from(last.x) - i64::from(first.x) + 1,
        i64::from(last.y) - i64::from(first.y) + 1,
    );
    if (columns * rows) as u64 > MAX_CELLS {
        return Err(FieldError::new(
            WHAT,
            "z",
            format!("{columns} × {rows} voxels is more than {MAX_CELLS}"),
        ));
    }
    let mut points = Vec::with_capacity((columns * rows) as usize);
    for y in first.y..=last.y {
        for x in first.x..=last.x {
            let centre = grid.key_to_pos(VoxelKey { x, y, z: layer.z });
            let at = clearance.at(map, &centre, obstacles)?;
            points.push((centre, at.distance));
        }
    }
    Ok(ClearanceSlice { points, max_distance })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::{StateFilter, VoxelState, test_maps, voxels_sorted};

    /// Every point of the slice is a centre of the layer at `z`, the slice covers the
    /// known voxels' extent, and each clearance is, by definition, the distance to the
    /// nearest occupied voxel's centre when that is within reach.
    #[test]
    fn a_slice_holds_the_layers_centres_and_their_distance_to_the_nearest_occupied_centre() {
        let hits = [
            Point::new(0.55, 0.05, 0.05),
            Point::new(0.45, -0.25, 0.05),
            Point::new(0.35, 0.3, 0.15),
        ];
        let (map, _) = test_maps::rays_from_origin(hits);
        let clearance = Clearance::of_map(&map, 0.5).unwrap();
        let occupied: Vec<Point> = voxels_sorted(&map, StateFilter::ALL)
            .into_iter()
            .filter(|(_, e)| e.state == VoxelState::Occupied)
            .map(|(k, _)| map.grid().key_to_pos(k))
            .collect();
        assert!(!occupied.is_empty());
        let z = 0.05;
        let slice = clearance_slice(&map, &clearance, z, Obstacles::Occupied).unwrap();
        let (low, high) = map_stats(&map).bounds.unwrap();
        let edge = map.grid().resolution();
        let columns = ((high.x - low.x) / edge).round() as usize;
        let rows = ((high.y - low.y) / edge).round() as usize;
        assert_eq!(slice.points.len(), columns * rows);
        let layer = map.grid().pos_to_key(&Point::new(0.0, 0.0, z)).unwrap().z;
        let mut within = 0;
        for (p, distance) in &slice.points {
            assert_eq!(map.grid().pos_to_key(p).unwrap().z, layer);
            let nearest = occupied
                .iter()
                .map(|o| (o - p).norm())
                .fold(f64::INFINITY, f64::min);
            match distance {
                Some(d) => {
                    within += 1;
                    assert!((d - nearest).abs() < 1e-9, "{p}: {d} vs {nearest}");
                }
                None => assert!(
                    nearest > slice.max_distance - 1e-9,
                    "{p}: none, nearest {nearest}"
                ),
            }
        }
        assert!(within > 0);
        let empty = test_maps::empty();
        let none = clearance_slice(
            &empty,
            &Clearance::of_map(&empty, 0.5).unwrap(),
            z,
            Obstacles::Occupied,
        );
        assert!(none.unwrap().points.is_empty());
        assert!(clearance_slice(&map, &clearance, f64::NAN, Obstacles::Occupied).is_err());
    }
}
