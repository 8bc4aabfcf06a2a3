//! Whether a path is free: a polyline with a safety radius is a tube, the voxels whose
//! centres lie within the radius of the polyline. The check says where along the path the
//! tube first meets an obstacle (an occupied voxel, or with [`Obstacles::OccupiedOrUnknown`]
//! any voxel not free) and which, what fraction of the tube's voxels are unknown (never
//! observed, or observed without confidence either way), and the least clearance along the
//! path and where — all on one map version.

use rustc_hash::FxHashSet;

use crate::error::FieldError;
use crate::geometry::Point;
use crate::mapping::{Clearance, Obstacles, OccupancyMap, VoxelKey, VoxelState};

const WHAT: &str = "path check";

/// Tube voxels one check takes at most.
pub const MAX_TUBE_VOXELS: usize = 20_000_000;

/// Where the tube first meets an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blocked {
    /// Metres along the path from its first waypoint.
    pub along: f64,
    /// The path's point there.
    pub point: Point,
    /// The occupied voxel met, and its centre.
    pub obstacle: (VoxelKey, Point),
}

/// The least clearance along the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeastClearance {
    /// Metres to the nearest occupied voxel's centre (from the voxel holding `point`).
    pub distance: f64,
    /// Metres along the path.
    pub along: f64,
    /// The path's point there.
    pub point: Point,
}

/// What a path check found.
#[derive(Debug, Clone, PartialEq)]
pub struct PathCheck {
    /// The path's length, metres.
    pub length: f64,
    /// Where the tube first meets an occupied voxel; `None`: it meets none.
    pub blocked: Option<Blocked>,
    /// The tube's voxels.
    pub tube_voxels: usize,
    /// Those that are unknown.
    pub unknown_voxels: usize,
    /// The least clearance along the path, sampled every half voxel; `None`: nothing
    /// occupied within the clearance field's maximum distance of any sample.
    pub least_clearance: Option<LeastClearance>,
}

impl PathCheck {
    /// The fraction of the tube's voxels that are unknown (0 for an empty tube).
    pub fn unknown_fraction(&self) -> f64 {
        if self.tube_voxels == 0 {
            0.0
        } else {
            self.unknown_voxels as f64 / self.tube_voxels as f64
        }
    }
}

/// Checks the polyline `waypoints` with safety radius `radius` (metres) on `map`, whose
/// clearance fields are `clearance`, against `obstacles`.
pub fn check_path(
    map: &dyn OccupancyMap,
    clearance: &Clearance,
    waypoints: &[Point],
    radius: f64,
    obstacles: Obstacles,
) -> Result<PathCheck, FieldError> {
    if waypoints.len() < 2 {
        return Err(FieldError::new(WHAT, "waypoints", "must be at least two points"));
    }
    for (i, p) in waypoints.iter().enumerate() {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(FieldError::new(
                WHAT,
                "waypoints",
                format_args!("point {i} is not finite"),
            ));
        }
    }
    if !radius.is_finite() || radius < 0.0 {
        return Err(FieldError::new(WHAT, "radius", "must be a finite distance ≥ 0"));
    }
    let grid = map.grid();
    let res = grid.resolution();
    let key_of = |p: &Point, field: &str| {
        grid.pos_to_key(p).ok_or_else(|| {
            FieldError::new(
                WHAT,
                field.to_owned(),
                format_args!("{p} is outside the map's key range"),
            )
        })
    };
    // The tube's voxels, segment by segment.
    let mut tube = FxHashSet::default();
    let mut starts = Vec::with_capacity(waypoints.len());
    let mut length = 0.0;
    for pair in waypoints.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        starts.push(length);
        length += (b - a).norm();
        let lo = Point::new(
            a.x.min(b.x) - radius,
            a.y.min(b.y) - radius,
            a.z.min(b.z) - radius,
        );
        let hi = Point::new(
            a.x.max(b.x) + radius,
            a.y.max(b.y) + radius,
            a.z.max(b.z) + radius,
        );
        let (klo, khi) = (key_of(&lo, "waypoints")?, key_of(&hi, "waypoints")?);
        let span = |l: i32, h: i32| (i64::from(h) - i64::from(l) + 1) as u64;
        let boxed = span(klo.x, khi.x) * span(klo.y, khi.y) * span(klo.z, khi.z);
        if boxed > MAX_TUBE_VOXELS as u64 * 4 {
            return Err(FieldError::new(
                WHAT,
                "waypoints",
                format_args!(
                    "a segment's tube spans {boxed} voxels; check at most {MAX_TUBE_VOXELS} at once"
                ),
            ));
        }
        for z in klo.z..=khi.z {
            for y in klo.y..=khi.y {
                for x in klo.x..=khi.x {
                    let k = VoxelKey::new(x, y, z);
                    if distance_to_segment(&grid.key_to_pos(k), &a, &b) <= radius {
                        tube.insert(k);
                    }
                }
            }
            if tube.len() > MAX_TUBE_VOXELS {
                return Err(FieldError::new(
                    WHAT,
                    "radius",
                    format_args!("the tube holds more than {MAX_TUBE_VOXELS} voxels: check a shorter path"),
                ));
            }
        }
    }
    let mut unknown_voxels = 0;
    let mut blocked: Option<Blocked> = None;
    for &k in &tube {
        let state = map.estimate(k).state;
        if state == VoxelState::Unknown {
            unknown_voxels += 1;
        }
        let obstacle = match obstacles {
            Obstacles::Occupied => state == VoxelState::Occupied,
            Obstacles::OccupiedOrUnknown => state != VoxelState::Free,
        };
        if obstacle {
            {
                let centre = grid.key_to_pos(k);
                if let Some(along) = first_contact(waypoints, &starts, &centre, radius)
                    && blocked.is_none_or(|b| (along, k) < (b.along, b.obstacle.0))
                {
                    blocked = Some(Blocked {
                        along,
                        point: point_at(waypoints, &starts, along),
                        obstacle: (k, centre),
                    });
                }
            }
        }
    }
    // The least clearance, every half voxel along the path.
    let mut least_clearance: Option<LeastClearance> = None;
    let samples = ((length / (0.5 * res)).ceil() as usize).max(1);
    for i in 0..=samples {
        let along = length * i as f64 / samples as f64;
        let point = point_at(waypoints, &starts, along);
        if let Some(distance) = clearance.at(map, &point, obstacles)?.distance
            && least_clearance.is_none_or(|l| distance < l.distance)
        {
            least_clearance = Some(LeastClearance {
                distance,
                along,
                point,
            });
        }
    }
    Ok(PathCheck {
        length,
        blocked,
        tube_voxels: tube.len(),
        unknown_voxels,
        least_clearance,
    })
}

fn distance_to_segment(p: &Point, a: &Point, b: &Point) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// The first distance along the path at which it comes within `radius` of `c`.
fn first_contact(waypoints: &[Point], starts: &[f64], c: &Point, radius: f64) -> Option<f64> {
    for (i, pair) in waypoints.windows(2).enumerate() {
        let (a, b) = (pair[0], pair[1]);
        let ab = b - a;
        let len = ab.norm();
        if len == 0.0 {
            if (c - a).norm() <= radius {
                return Some(starts[i]);
            }
            continue;
        }
        let u = ab / len;
        // |a + u s − c|² = r²: s² − 2 s (u·(c − a)) + |c − a|² − r² = 0.
        let ac = c - a;
        let along = u.dot(&ac);
        let disc = along * along - (ac.norm_squared() - radius * radius);
        if disc < 0.0 {
            continue;
        }
        let s = (along - disc.sqrt()).max(0.0);
        if s <= len {
            return Some(starts[i] + s);
        }
    }
    None
}

fn point_at(waypoints: &[Point], starts: &[f64], along: f64) -> Point {
    let i = starts.partition_point(|s| *s <= along).saturating_sub(1);
    let (a, b) = (waypoints[i], waypoints[i + 1]);
    let len = (b - a).norm();
    if len == 0.0 {
        return a;
    }
    a + (b - a) * ((along - starts[i]) / len).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::{LogOddsMap, test_maps};

    /// A log-odds map at 0.1 m: a wall of hits at x = 1.05 (y, z from −0.25 to 0.25),
    /// seen from the origin, so the space before it is free and beyond it unknown.
    fn wall() -> LogOddsMap {
        let face = (-2..=2).flat_map(|j| {
            (-2..=2).map(move |k| Point::new(1.05, 0.05 + 0.1 * f64::from(j), 0.05 + 0.1 * f64::from(k)))
        });
        test_maps::rays_from_origin(face).0
    }

    #[test]
    fn a_path_through_the_wall_stops_at_its_first_voxel() {
        let map = wall();
        let clearance = Clearance::of_map(&map, 1.0).unwrap();
        let path = [Point::new(0.05, 0.05, 0.05), Point::new(2.05, 0.05, 0.05)];
        let check = check_path(&map, &clearance, &path, 0.01, Obstacles::Occupied).unwrap();
        let blocked = check.blocked.unwrap();
        assert_eq!(blocked.obstacle.0, VoxelKey::new(10, 0, 0));
        assert!((blocked.along - 0.99).abs() < 1e-9, "{blocked:?}");
        assert!((check.length - 2.0).abs() < 1e-12);
        // Beyond the wall, nothing was seen: the voxels from x = 1.15 on are unknown.
        assert_eq!(check.tube_voxels, 21);
        assert_eq!(check.unknown_voxels, 10);
        let least = check.least_clearance.unwrap();
        assert_eq!(least.distance, 0.0);
        // With unknown as an obstacle the tube first meets the unseen water beside the
        // first free voxels, not the wall.
        let wary = check_path(&map, &clearance, &path, 0.15, Obstacles::OccupiedOrUnknown).unwrap();
        let first = wary.blocked.unwrap();
        assert!(first.along < 0.2, "{first:?}");
        assert_eq!(map.estimate(first.obstacle.0).state, VoxelState::Unknown);
    }

    #[test]
    fn grazing_closer_than_the_radius_is_blocked_and_farther_is_not() {
        let map = wall();
        let clearance = Clearance::of_map(&map, 1.0).unwrap();
        // Along the wall's face, 0.3 m in front of it (centres at x = 1.05).
        let path = [Point::new(0.75, -1.0, 0.05), Point::new(0.75, 1.0, 0.05)];
        let near = check_path(&map, &clearance, &path, 0.35, Obstacles::Occupied).unwrap();
        let blocked = near.blocked.unwrap();
        assert!(blocked.obstacle.1.x > 1.0);
        let far = check_path(&map, &clearance, &path, 0.25, Obstacles::Occupied).unwrap();
        assert!(far.blocked.is_none(), "{far:?}");
        let least = far.least_clearance.unwrap();
        assert!((least.distance - 0.3).abs() < 1e-9, "{least:?}");
    }

    #[test]
    fn bad_paths_are_named() {
        let map = wall();
        let clearance = Clearance::of_map(&map, 1.0).unwrap();
        let a = Point::new(0.0, 0.0, 0.0);
        let err = |w: &[Point], r: f64| {
            check_path(&map, &clearance, w, r, Obstacles::Occupied)
                .unwrap_err()
                .field
        };
        assert_eq!(err(&[a], 0.1), "waypoints");
        assert_eq!(err(&[a, Point::new(f64::NAN, 0.0, 0.0)], 0.1), "waypoints");
        assert_eq!(err(&[a, Point::new(1.0, 0.0, 0.0)], -1.0), "radius");
        assert_eq!(err(&[a, Point::new(1e3, 0.0, 0.0)], 10.0), "waypoints");
    }
}
