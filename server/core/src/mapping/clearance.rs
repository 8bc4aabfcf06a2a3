//! What a planner asks of a map: how far a point is from the nearest obstacle (an occupied
//! voxel), from a [`DistanceField`] kept with the map insert by insert.
//!
//! Distances are between voxel centres: a point stands for the voxel that holds it, and
//! its clearance is the distance from that voxel's centre to the nearest occupied voxel's
//! centre, exact on the grid, up to the field's maximum distance.

use nalgebra::Vector3;

use crate::error::FieldError;
use crate::geometry::Point;
use crate::mapping::distance_field::{DistanceField, MAX_REACH_VOXELS};
use crate::mapping::{OccupancyMap, StateFilter, VoxelKey, VoxelState};

const WHAT: &str = "clearance";

/// The distance field of a map's occupied voxels.
#[derive(Debug, Clone)]
pub struct Clearance {
    field: DistanceField,
    resolution: f64,
}

/// A point's clearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointClearance {
    /// The voxel holding the point.
    pub key: VoxelKey,
    /// Metres to the nearest occupied voxel's centre; `None` beyond the maximum distance.
    pub distance: Option<f64>,
    /// The nearest occupied voxel and its centre.
    pub obstacle: Option<(VoxelKey, Point)>,
    /// The unit direction in which the distance grows fastest, away from the obstacle
    /// (`None` beyond the maximum distance, or in the obstacle itself).
    pub gradient: Option<Vector3<f64>>,
}

impl Clearance {
    /// The field of `map`'s occupied voxels, up to `max_distance` metres: whole voxels,
    /// at least 1 and at most 126 of them.
    pub fn of_map(map: &dyn OccupancyMap, max_distance: f64) -> Result<Self, FieldError> {
        let resolution = map.grid().resolution();
        if !max_distance.is_finite() || max_distance <= 0.0 {
            return Err(FieldError::new(
                WHAT,
                "max_distance",
                "must be positive and finite",
            ));
        }
        let reach = (max_distance / resolution + 1e-9)
            .floor()
            .clamp(1.0, f64::from(MAX_REACH_VOXELS));
        let mut field = DistanceField::new(reach as i32)?;
        let occupied: Vec<VoxelKey> = map
            .known_voxels_unsorted()
            .filter(|(_, e)| StateFilter::OCCUPIED.accepts(e.state))
            .map(|(k, _)| k)
            .collect();
        field.update(&occupied, &[]);
        Ok(Self { field, resolution })
    }

    /// The maximum distance it holds, metres.
    pub fn max_distance(&self) -> f64 {
        f64::from(self.field.reach()) * self.resolution
    }

    /// Brings the field up to date with `map` after an insert that changed `changed`.
    pub fn follow(&mut self, map: &dyn OccupancyMap, changed: &[VoxelKey]) {
        let (mut added, mut removed) = (Vec::new(), Vec::new());
        for &k in changed {
            let occupied = map.lookup(k).is_some_and(|e| e.state == VoxelState::Occupied);
            match (occupied, self.field.is_obstacle(k)) {
                (true, false) => added.push(k),
                (false, true) => removed.push(k),
                _ => {}
            }
        }
        if !added.is_empty() || !removed.is_empty() {
            self.field.update(&added, &removed);
        }
    }

    /// The field's storage, bytes.
    pub fn memory_bytes(&self) -> usize {
        self.field.memory_bytes()
    }

    /// The clearance at `point` of `map` (the map this field follows).
    pub fn at(&self, map: &dyn OccupancyMap, point: &Point) -> Result<PointClearance, FieldError> {
        let grid = map.grid();
        let key = grid.pos_to_key(point).ok_or_else(|| {
            FieldError::new(
                WHAT,
                "point",
                format_args!("{point} is outside the map's key range"),
            )
        })?;
        let Some(nearest) = self.field.nearest(key) else {
            return Ok(PointClearance {
                key,
                distance: None,
                obstacle: None,
                gradient: None,
            });
        };
        let (here, there) = (grid.key_to_pos(key), grid.key_to_pos(nearest.obstacle));
        let away = here - there;
        Ok(PointClearance {
            key,
            distance: Some(f64::from(nearest.squared_voxels).sqrt() * self.resolution),
            obstacle: Some((nearest.obstacle, there)),
            gradient: (nearest.squared_voxels > 0).then(|| away / away.norm()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::{LogOddsMap, LogOddsParams, Scan, ScanPoint};

    #[test]
    fn clearance_is_the_distance_to_the_nearest_occupied_centre() {
        let mut map = LogOddsMap::new(LogOddsParams {
            resolution: 0.1,
            ..LogOddsParams::default()
        })
        .unwrap();
        let scan = Scan {
            origin: Point::new(0.05, 0.05, 0.05),
            points: vec![ScanPoint {
                position: Point::new(0.55, 0.05, 0.05),
                noise_var: 1.0,
            }],
        };
        let report = map.insert(&scan).unwrap();
        let mut clearance = Clearance::of_map(&map, 0.5).unwrap();
        assert_eq!(clearance.max_distance(), 0.5);
        let empty = Clearance::of_map(
            &LogOddsMap::new(LogOddsParams {
                resolution: 0.1,
                ..LogOddsParams::default()
            })
            .unwrap(),
            0.5,
        )
        .unwrap();
        let mut followed = empty.clone();
        followed.follow(&map, &report.changed);
        for c in [&clearance, &followed] {
            let at = c.at(&map, &Point::new(0.25, 0.05, 0.05)).unwrap();
            assert!((at.distance.unwrap() - 0.3).abs() < 1e-12, "{at:?}");
            assert_eq!(at.obstacle.unwrap().0, VoxelKey::new(5, 0, 0));
            let g = at.gradient.unwrap();
            assert!((g - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
            let inside = c.at(&map, &Point::new(0.55, 0.05, 0.05)).unwrap();
            assert_eq!((inside.distance, inside.gradient), (Some(0.0), None));
            let far = c.at(&map, &Point::new(-1.0, 0.05, 0.05)).unwrap();
            assert_eq!(far.distance, None);
        }
        assert!((Clearance::of_map(&map, 20.0).unwrap().max_distance() - 12.6).abs() < 1e-9);
        assert_eq!(Clearance::of_map(&map, 0.05).unwrap().max_distance(), 0.1);
        assert_eq!(
            Clearance::of_map(&map, f64::NAN).unwrap_err().field,
            "max_distance"
        );
        clearance.follow(&map, &[]);
    }
}
