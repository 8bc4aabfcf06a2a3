//! Changes to a map that are not data: octomap_server's `reset` and `clear_bbx`. Both
//! forget — the voxels become unknown, as if never observed, and later scans map them
//! again — because a voxel's state is the sum of what its keyframes said (the GP backends
//! fuse in information form, log-odds adds), and "free" is an observation no edit has.

use crate::error::FieldError;
use crate::geometry::{Point, inside_box};
use crate::mapping::{InsertReport, OccupancyMap, StateFilter, VoxelGrid, VoxelKey, voxels_in_box};

/// What to forget of a map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MapEdit {
    /// Every voxel (octomap_server's `reset`).
    Reset,
    /// Every voxel of the axis-aligned box `[min, max]`, map frame: the voxels
    /// [`voxels_in_box`] lists, those whose centre lies in the box, faces included
    /// (octomap_server's `clear_bbx` walks octomap's `leaf_bbx`, which also takes the
    /// voxels the box only touches).
    ClearBox {
        /// Lowest corner, metres.
        min: Point,
        /// Highest corner, metres.
        max: Point,
    },
}

impl MapEdit {
    /// Refuses a box with a non-finite corner or `min > max` on an axis.
    pub fn validate(&self) -> Result<(), FieldError> {
        if let MapEdit::ClearBox { min, max } = self {
            for (field, p) in [("min", min), ("max", max)] {
                if !p.coords.iter().all(|v| v.is_finite()) {
                    return Err(FieldError::new(
                        "clear box",
                        field,
                        format_args!("must be finite, got {p}"),
                    ));
                }
            }
            if (0..3).any(|a| min[a] > max[a]) {
                return Err(FieldError::new(
                    "clear box",
                    "min",
                    format_args!("must not exceed max on any axis: {min} vs {max}"),
                ));
            }
        }
        Ok(())
    }

    /// Whether it forgets a voxel: every one for a reset, those whose centre lies in the
    /// box for a cleared box.
    pub fn forgets(&self, grid: &VoxelGrid, key: VoxelKey) -> bool {
        match self {
            MapEdit::Reset => true,
            MapEdit::ClearBox { min, max } => inside_box(&grid.key_to_pos(key), min, max),
        }
    }

    /// Applies it: one version step, reporting the voxels that had data. A refused edit
    /// leaves the map unchanged.
    pub fn apply(&self, map: &mut dyn OccupancyMap) -> Result<InsertReport, FieldError> {
        self.validate()?;
        let keys: Vec<_> = match self {
            MapEdit::Reset => map.known_voxels_unsorted().map(|(k, _)| k).collect(),
            MapEdit::ClearBox { min, max } => voxels_in_box(map, min, max, StateFilter::ALL)?
                .into_iter()
                .map(|v| v.key)
                .collect(),
        };
        Ok(map.forget(&keys))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::{Backend, Scan, ScanPoint, StateCounts, VoxelState, new_map, voxels_sorted};
    use crate::rng::SeededRng;

    /// A scan of a random patch of wall at `x`, seen from the origin.
    fn wall(rng: &mut SeededRng, x: f64) -> Scan {
        let points = (0..300)
            .map(|_| ScanPoint {
                position: Point::new(
                    x + rng.uniform() * 0.1,
                    rng.uniform() * 0.8 - 0.4,
                    rng.uniform() * 0.8 - 0.4,
                ),
                noise_var: 0.01 + 0.05 * rng.uniform(),
            })
            .collect();
        Scan {
            origin: Point::origin(),
            points,
        }
    }

    /// Every voxel with data and its probability, sorted by key.
    fn cells(map: &dyn OccupancyMap) -> Vec<(VoxelKey, f64)> {
        voxels_sorted(map, StateFilter::ALL)
            .into_iter()
            .map(|(k, e)| (k, e.probability))
            .collect()
    }

    /// Each voxel's state is what its own keyframes said: after `first`, a cleared box,
    /// then `second`, a voxel inside the box is as `second` alone maps it, and one outside
    /// as both do — for every backend.
    #[test]
    fn a_cleared_box_holds_only_what_was_mapped_after_it() {
        for backend in [Backend::Gpc, Backend::Gp, Backend::LogOdds] {
            let mut rng = SeededRng::new(7);
            let (first, second) = (wall(&mut rng, 1.0), wall(&mut rng, 1.02));
            let (min, max) = (Point::new(0.3, -0.1, -0.2), Point::new(1.05, 0.25, 0.1));
            let mut edited = new_map(backend, "tank").unwrap();
            edited.insert(&first).unwrap();
            let before = edited.version();
            let report = MapEdit::ClearBox { min, max }.apply(edited.as_mut()).unwrap();
            assert_eq!(report.version, before + 1, "{backend:?}: one version step");
            assert!(!report.changed.is_empty(), "{backend:?}: the box held data");
            let grid = edited.grid();
            let in_box = |k: &VoxelKey| inside_box(&grid.key_to_pos(*k), &min, &max);
            assert!(report.changed.iter().all(in_box), "{backend:?}");
            assert!(
                edited.known_voxels_unsorted().all(|(k, _)| !in_box(&k)),
                "{backend:?}: nothing left in the box"
            );
            assert_eq!(
                edited.state_counts(),
                StateCounts::walked(edited.as_ref()),
                "{backend:?}"
            );
            edited.insert(&second).unwrap();

            let mut both = new_map(backend, "tank").unwrap();
            both.insert(&first).unwrap();
            both.insert(&second).unwrap();
            let mut after = new_map(backend, "tank").unwrap();
            after.insert(&second).unwrap();
            let expected: Vec<(VoxelKey, f64)> = cells(both.as_ref())
                .into_iter()
                .filter(|(k, _)| !in_box(k))
                .chain(cells(after.as_ref()).into_iter().filter(|(k, _)| in_box(k)))
                .collect::<std::collections::BTreeMap<_, _>>()
                .into_iter()
                .collect();
            assert_eq!(cells(edited.as_ref()), expected, "{backend:?}");
            assert_eq!(
                edited.state_counts(),
                StateCounts::walked(edited.as_ref()),
                "{backend:?}"
            );
        }
    }

    /// A reset forgets everything and frees the voxel storage; the map then maps as a new
    /// one, its version going on.
    #[test]
    fn a_reset_map_is_empty_and_maps_as_a_new_one() {
        for backend in [Backend::Gpc, Backend::LogOdds] {
            let mut rng = SeededRng::new(3);
            let (first, second) = (wall(&mut rng, 1.0), wall(&mut rng, 1.5));
            let mut map = new_map(backend, "tank").unwrap();
            let empty_bytes = map.memory_bytes();
            map.insert(&first).unwrap();
            let known = map.known_count();
            let report = MapEdit::Reset.apply(map.as_mut()).unwrap();
            assert_eq!((report.version, report.changed.len()), (2, known));
            assert_eq!(
                (map.known_count(), map.state_counts()),
                (0, StateCounts::default())
            );
            assert!(map.memory_bytes() <= empty_bytes.max(64), "{backend:?}");
            assert_eq!(map.estimate(report.changed[0]).state, VoxelState::Unknown);
            assert!(!map.estimate(report.changed[0]).observed);
            map.insert(&second).unwrap();
            let mut fresh = new_map(backend, "tank").unwrap();
            fresh.insert(&second).unwrap();
            assert_eq!(cells(map.as_ref()), cells(fresh.as_ref()), "{backend:?}");
            assert_eq!(map.version(), 3);
        }
    }

    /// Bad boxes are refused naming the field, and change nothing.
    #[test]
    fn bad_boxes_are_refused_and_change_nothing() {
        let mut map = new_map(Backend::LogOdds, "tank").unwrap();
        map.insert(&wall(&mut SeededRng::new(1), 1.0)).unwrap();
        let before = cells(map.as_ref());
        let nan = MapEdit::ClearBox {
            min: Point::new(f64::NAN, 0.0, 0.0),
            max: Point::new(1.0, 1.0, 1.0),
        };
        let inverted = MapEdit::ClearBox {
            min: Point::new(0.0, 2.0, 0.0),
            max: Point::new(1.0, 1.0, 1.0),
        };
        assert!(nan.apply(map.as_mut()).unwrap_err().to_string().contains("min"));
        assert!(
            inverted
                .apply(map.as_mut())
                .unwrap_err()
                .to_string()
                .contains("must not exceed max")
        );
        assert_eq!((cells(map.as_ref()), map.version()), (before, 1));
    }
}
