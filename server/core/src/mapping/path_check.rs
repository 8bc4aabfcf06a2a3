//! Whether a path is free: a polyline with a safety radius is a tube, the voxels whose
//! centres lie within the radius of the polyline. The check says where along the path the
//! tube first meets an obstacle (an occupied voxel, or with [`Obstacles::OccupiedOrUnknown`]
//! any voxel not free) and which, what fraction of the tube's voxels are unknown (never
//! observed, or observed without confidence either way), and the least clearance along the
//! path and where — all on one map version.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rustc_hash::FxHashMap;

use crate::error::FieldError;
use crate::geometry::Point;
use crate::mapping::voxel_set::{BLOCK, BlockBits};
use crate::mapping::{Clearance, Obstacles, OccupancyMap, VoxelGrid, VoxelKey};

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
    // The tube's voxels as runs along x, segment by segment, then their union.
    let (mut runs, mut voxels) = (Vec::new(), 0);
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
        let before = runs.len();
        segment_runs(&grid, &a, &b, radius, (klo, khi), &mut runs);
        voxels += runs[before..].iter().map(Run::len).sum::<usize>();
        if voxels > MAX_TUBE_VOXELS {
            return Err(FieldError::new(
                WHAT,
                "radius",
                format_args!("the tube holds more than {MAX_TUBE_VOXELS} voxels: check a shorter path"),
            ));
        }
    }
    let runs = union(runs);
    let tube = count_tube(clearance, &runs, obstacles);
    let blocked =
        first_contact_among(&grid, waypoints, &starts, radius, tube.candidates).map(|(along, k)| Blocked {
            along,
            point: point_at(waypoints, &starts, along),
            obstacle: (k, grid.key_to_pos(k)),
        });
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
        tube_voxels: tube.voxels,
        unknown_voxels: tube.voxels - tube.occupied - tube.free,
        least_clearance,
    })
}

/// Voxels `x0..=x1` of the row at (`y`, `z`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Run {
    z: i32,
    y: i32,
    x0: i32,
    x1: i32,
}

impl Run {
    fn len(&self) -> usize {
        (self.x1 - self.x0 + 1) as usize
    }
}

/// Appends the runs of the voxels whose centres are within `radius` of the segment
/// `a`–`b`, among the keys `bounds`. A capsule is convex, so it meets each row in one run
/// and each plane z = const in rows of one run of y: each is found from a point of the
/// segment nearest it by bisection on the voxel test itself.
fn segment_runs(
    grid: &VoxelGrid,
    a: &Point,
    b: &Point,
    radius: f64,
    (lo, hi): (VoxelKey, VoxelKey),
    runs: &mut Vec<Run>,
) {
    let res = grid.resolution();
    let d = b - a;
    // The segment's parameter nearest a line of constant `(u, v)` coordinates, where
    // `(du, dv)` is the segment's direction and `(au, av)` its start in them.
    let nearest_t = |au: f64, av: f64, du: f64, dv: f64, u: f64, v: f64| {
        let dd = du * du + dv * dv;
        if dd > 0.0 {
            (((u - au) * du + (v - av) * dv) / dd).clamp(0.0, 1.0)
        } else {
            0.5
        }
    };
    // A row meets the tube if its distance to the segment (in the y–z plane, padded
    // against rounding: the x test below is exact) is within the radius.
    let (ayz, byz) = (Point::new(0.0, a.y, a.z), Point::new(0.0, b.y, b.z));
    for z in lo.z..=hi.z {
        let zc = grid.key_to_pos(VoxelKey::new(0, 0, z)).z;
        // In the plane z = zc, the segment's point nearest the line along y.
        let t = if d.z != 0.0 {
            ((zc - a.z) / d.z).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let row_meets = |y: i32| {
            let c = grid.key_to_pos(VoxelKey::new(0, y, z));
            distance_to_segment(&Point::new(0.0, c.y, c.z), &ayz, &byz) <= radius * (1.0 + 1e-12) + 1e-12
        };
        let Some((y0, y1)) = run_around(a.y + d.y * t, res, lo.y, hi.y, row_meets) else {
            continue;
        };
        for y in y0..=y1 {
            let t = nearest_t(a.y, a.z, d.y, d.z, grid.key_to_pos(VoxelKey::new(0, y, z)).y, zc);
            let inside =
                |x: i32| distance_to_segment(&grid.key_to_pos(VoxelKey::new(x, y, z)), a, b) <= radius;
            if let Some((x0, x1)) = run_around(a.x + d.x * t, res, lo.x, hi.x, inside) {
                runs.push(Run { z, y, x0, x1 });
            }
        }
    }
}

/// The keys `k` in `lo..=hi` with `inside(k)`, which must be one run, holding the centre
/// nearest `at` (metres) on one side or the other if it holds any.
fn run_around(at: f64, res: f64, lo: i32, hi: i32, inside: impl Fn(i32) -> bool) -> Option<(i32, i32)> {
    let below = ((at / res - 0.5).floor() as i64).clamp(i64::from(lo), i64::from(hi)) as i32;
    let seed = [below, below.saturating_add(1).min(hi)]
        .into_iter()
        .find(|k| inside(*k))?;
    // The last inside key on each side, by bisection between one inside and one not.
    let edge = |mut yes: i32, mut no: i64| {
        while (i64::from(yes) - no).abs() > 1 {
            let mid = ((i64::from(yes) + no) / 2) as i32;
            if inside(mid) {
                yes = mid;
            } else {
                no = i64::from(mid);
            }
        }
        yes
    };
    Some((edge(seed, i64::from(lo) - 1), edge(seed, i64::from(hi) + 1)))
}

/// The union of `runs`, each voxel in one run, ordered by the column of blocks (along x)
/// they lie in, then by row.
fn union(mut runs: Vec<Run>) -> Vec<Run> {
    runs.sort_unstable_by_key(|r| (r.z.div_euclid(BLOCK), r.y.div_euclid(BLOCK), r.z, r.y, r.x0));
    let mut out: Vec<Run> = Vec::with_capacity(runs.len());
    for r in runs {
        match out.last_mut() {
            Some(last) if (last.z, last.y) == (r.z, r.y) && r.x0 <= last.x1 + 1 => {
                last.x1 = last.x1.max(r.x1);
            }
            _ => out.push(r),
        }
    }
    out
}

/// What the tube holds.
#[derive(Debug, Default)]
struct TubeCounts {
    voxels: usize,
    occupied: usize,
    free: usize,
    /// The obstacle voxels, as (the row's first voxel in a block, which of its 8 voxels).
    candidates: Vec<(VoxelKey, u8)>,
}

/// Counts the voxels of `runs` (a union) that are occupied and free, from the fields'
/// voxel sets: 8 voxels of a row at a time, each block looked up once for the 64 rows of
/// it that the runs cross.
fn count_tube(clearance: &Clearance, runs: &[Run], obstacles: Obstacles) -> TubeCounts {
    let (occupied, free) = (clearance.occupied_voxels(), clearance.free_voxels());
    let mut counts = TubeCounts::default();
    let row_of = |bits: Option<&BlockBits>, y: i32, z: i32| {
        bits.map_or(0u8, |b| {
            (b[z.rem_euclid(BLOCK) as usize] >> (8 * y.rem_euclid(BLOCK))) as u8
        })
    };
    // Runs in the same (y, z) block column, and that column's blocks by x as looked up.
    let mut blocks: FxHashMap<i32, (Option<&BlockBits>, Option<&BlockBits>)> = FxHashMap::default();
    let mut column = None;
    for r in runs {
        let here = (r.z.div_euclid(BLOCK), r.y.div_euclid(BLOCK));
        if column != Some(here) {
            column = Some(here);
            blocks.clear();
        }
        counts.voxels += r.len();
        for bx in r.x0.div_euclid(BLOCK)..=r.x1.div_euclid(BLOCK) {
            let (occ, fr) = *blocks.entry(bx).or_insert_with(|| {
                let b = VoxelKey::new(bx, here.1, here.0);
                (occupied.block(b), free.block(b))
            });
            let from = (r.x0 - bx * BLOCK).max(0);
            let to = (r.x1 - bx * BLOCK).min(BLOCK - 1);
            let mask = ((1u32 << (to + 1)) - (1u32 << from)) as u8;
            let (o, f) = (row_of(occ, r.y, r.z) & mask, row_of(fr, r.y, r.z) & mask);
            counts.occupied += o.count_ones() as usize;
            counts.free += f.count_ones() as usize;
            let hits = match obstacles {
                Obstacles::Occupied => o,
                Obstacles::OccupiedOrUnknown => mask & !f,
            };
            if hits != 0 {
                counts
                    .candidates
                    .push((VoxelKey::new(bx * BLOCK, r.y, r.z), hits));
            }
        }
    }
    counts
}

/// The first contact along the path among the obstacle voxels `candidates`, and the
/// voxel (the least key among equals): candidates are taken in order of a lower bound
/// of their contact, until it passes the best found.
fn first_contact_among(
    grid: &VoxelGrid,
    waypoints: &[Point],
    starts: &[f64],
    radius: f64,
    candidates: Vec<(VoxelKey, u8)>,
) -> Option<(f64, VoxelKey)> {
    // On segment j, a centre c is met no sooner than starts[j] + u·(c − a) − radius;
    // over a candidate's voxels (one row), that is least at its first or last.
    let bound = |(row, hits): (VoxelKey, u8)| {
        let first = grid.key_to_pos(row.offset(hits.trailing_zeros() as i32, 0, 0));
        let last = grid.key_to_pos(row.offset(7 - hits.leading_zeros() as i32, 0, 0));
        waypoints
            .windows(2)
            .zip(starts)
            .map(|(pair, start)| {
                let ab = pair[1] - pair[0];
                let len = ab.norm();
                let ahead = if len > 0.0 {
                    let u = ab / len;
                    u.dot(&(first - pair[0])).min(u.dot(&(last - pair[0]))) - radius
                } else {
                    0.0
                };
                start + ahead.max(0.0)
            })
            .fold(f64::INFINITY, f64::min)
    };
    // Bounds are ≥ 0, so their bits order as they do.
    let mut heap: BinaryHeap<Reverse<(u64, usize)>> = candidates
        .iter()
        .enumerate()
        .map(|(i, c)| Reverse((bound(*c).to_bits(), i)))
        .collect();
    let mut best: Option<(f64, VoxelKey)> = None;
    while let Some(Reverse((b, i))) = heap.pop() {
        if best.is_some_and(|(along, _)| f64::from_bits(b) > along) {
            break;
        }
        let (row, hits) = candidates[i];
        for x in (0..8).filter(|x| hits >> x & 1 == 1) {
            let k = row.offset(x, 0, 0);
            if let Some(along) = first_contact(waypoints, starts, &grid.key_to_pos(k), radius)
                && best.is_none_or(|b| (along, k) < b)
            {
                best = Some((along, k));
            }
        }
    }
    best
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
        // The segment is within the radius for s in [along − √disc, along + √disc]; it
        // meets c where that interval meets [0, len]. (A c behind a, on the segment's line
        // extended, has both ends below 0: no contact here, whatever a later segment does.)
        let (enter, leave) = (along - disc.sqrt(), along + disc.sqrt());
        if leave >= 0.0 && enter <= len {
            return Some(starts[i] + enter.max(0.0));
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
    use crate::mapping::{LogOddsMap, VoxelState, test_maps};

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

    /// The first distance along the path within `radius` of `c`, by the definition and
    /// nothing shared with the code under test: segment by segment, the point nearest
    /// `c`; if that is within the radius, the distance to `c` falls towards it, so the
    /// first point within is found by bisection from the segment's start.
    fn contact_by_definition(waypoints: &[Point], c: &Point, radius: f64) -> Option<f64> {
        let mut start = 0.0;
        for w in waypoints.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = (b - a).norm();
            let at = |s: f64| if len > 0.0 { a + (b - a) * (s / len) } else { a };
            let nearest = if len > 0.0 {
                ((c - a).dot(&(b - a)) / len).clamp(0.0, len)
            } else {
                0.0
            };
            if (at(nearest) - c).norm() <= radius {
                if (at(0.0) - c).norm() <= radius {
                    return Some(start);
                }
                let (mut outside, mut inside) = (0.0, nearest);
                for _ in 0..200 {
                    let mid = 0.5 * (outside + inside);
                    if (at(mid) - c).norm() <= radius {
                        inside = mid;
                    } else {
                        outside = mid;
                    }
                }
                return Some(start + inside);
            }
            start += len;
        }
        None
    }

    /// The check by its definition: every voxel of the waypoints' box tested against
    /// every segment, and its state read from the map.
    fn brute_force(
        map: &LogOddsMap,
        waypoints: &[Point],
        radius: f64,
        obstacles: Obstacles,
    ) -> (usize, usize, Option<(f64, VoxelKey)>) {
        let grid = map.grid();
        let mut starts = vec![0.0];
        for pair in waypoints.windows(2) {
            starts.push(starts.last().unwrap() + (pair[1] - pair[0]).norm());
        }
        let corner = |f: fn(f64, f64) -> f64, pad: f64| {
            let c = waypoints.iter().fold(waypoints[0], |c, p| {
                Point::new(f(c.x, p.x), f(c.y, p.y), f(c.z, p.z))
            });
            grid.pos_to_key(&Point::new(c.x + pad, c.y + pad, c.z + pad))
                .unwrap()
        };
        let (lo, hi) = (corner(f64::min, -radius), corner(f64::max, radius));
        let (mut tube, mut unknown, mut first) = (0, 0, None::<(f64, VoxelKey)>);
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let k = VoxelKey::new(x, y, z);
                    let c = grid.key_to_pos(k);
                    if !waypoints
                        .windows(2)
                        .any(|w| distance_to_segment(&c, &w[0], &w[1]) <= radius)
                    {
                        continue;
                    }
                    tube += 1;
                    let state = map.estimate(k).state;
                    unknown += usize::from(state == VoxelState::Unknown);
                    let obstacle = match obstacles {
                        Obstacles::Occupied => state == VoxelState::Occupied,
                        Obstacles::OccupiedOrUnknown => state != VoxelState::Free,
                    };
                    if obstacle
                        && let Some(along) = contact_by_definition(waypoints, &c, radius)
                        && first.is_none_or(|f| (along, k) < f)
                    {
                        first = Some((along, k));
                    }
                }
            }
        }
        (tube, unknown, first)
    }

    /// A path that turns back: an obstacle beside its second segment lies on the first
    /// segment's line extended behind the start. It is met on the second segment, not at
    /// the start (found checking answers against their definition).
    #[test]
    fn an_obstacle_behind_the_start_of_a_turning_path_is_met_where_the_path_reaches_it() {
        let (map, _) = test_maps::rays_from_origin([Point::new(-0.55, 0.15, 0.05)]);
        let clearance = Clearance::of_map(&map, 0.5).unwrap();
        let waypoints = [
            Point::new(0.05, 0.05, 0.05),
            Point::new(1.05, 0.05, 0.05),
            Point::new(-1.05, 0.25, 0.05),
        ];
        let check = check_path(&map, &clearance, &waypoints, 0.3, Obstacles::Occupied).unwrap();
        let blocked = check.blocked.expect("the second segment passes the obstacle");
        let obstacle = blocked.obstacle.1;
        assert!(
            (obstacle - waypoints[0]).norm() > 0.3,
            "the obstacle is off the start: {obstacle}"
        );
        let expected = contact_by_definition(&waypoints, &obstacle, 0.3).unwrap();
        assert!(blocked.along > 1.0, "{blocked:?}");
        assert!(
            (blocked.along - expected).abs() < 1e-9,
            "{blocked:?} vs {expected}"
        );
    }

    #[test]
    fn random_polylines_on_random_maps_equal_brute_force() {
        let mut rng = crate::rng::SeededRng::new(5);
        let mut map = test_maps::empty();
        let mut clearance = Clearance::of_map(&map, 0.5).unwrap();
        let mut checked = [0usize; 3];
        for step in 0..8 {
            let hits: Vec<Point> = (0..12)
                .map(|_| {
                    Point::new(
                        0.3 + 1.2 * rng.uniform(),
                        -0.8 + 1.6 * rng.uniform(),
                        -0.8 + 1.6 * rng.uniform(),
                    )
                })
                .collect();
            let report = map.insert(&test_maps::scan_from_origin(hits)).unwrap();
            clearance.follow(&map, &report.changed);
            for _ in 0..25 {
                let n = 2 + (rng.uniform() * 3.0) as usize;
                let mut w: Vec<Point> = (0..n)
                    .map(|_| {
                        Point::new(
                            -0.5 + 2.5 * rng.uniform(),
                            -1.0 + 2.0 * rng.uniform(),
                            -1.0 + 2.0 * rng.uniform(),
                        )
                    })
                    .collect();
                if rng.uniform() < 0.2 {
                    // Axis-aligned and repeated waypoints.
                    w[1] = Point::new(w[0].x + 1.3, w[0].y, w[0].z);
                    w.push(w[n - 1]);
                }
                let radius = if rng.uniform() < 0.1 {
                    0.0
                } else {
                    0.4 * rng.uniform()
                };
                for obstacles in [Obstacles::Occupied, Obstacles::OccupiedOrUnknown] {
                    let check = check_path(&map, &clearance, &w, radius, obstacles).unwrap();
                    let (tube, unknown, first) = brute_force(&map, &w, radius, obstacles);
                    let context = format!("step {step}, {w:?}, radius {radius}, {obstacles:?}");
                    assert_eq!(
                        (check.tube_voxels, check.unknown_voxels),
                        (tube, unknown),
                        "{context}"
                    );
                    // Where the tube is first met agrees to rounding, and the voxel named is
                    // met there.
                    match (check.blocked, first) {
                        (None, None) => {}
                        (Some(blocked), Some((along, _))) => {
                            assert!(
                                (blocked.along - along).abs() < 1e-9,
                                "{blocked:?} vs {first:?}: {context}"
                            );
                            let named = contact_by_definition(&w, &blocked.obstacle.1, radius);
                            assert!(
                                named.is_some_and(|n| (n - along).abs() < 1e-9),
                                "{blocked:?} is met at {named:?}, the first contact at {along}: {context}"
                            );
                        }
                        (found, expected) => panic!("{found:?} vs {expected:?}: {context}"),
                    }
                    checked[0] += 1;
                    checked[1] += usize::from(first.is_some());
                    checked[2] += usize::from(unknown > 0 && unknown < tube);
                }
            }
        }
        // Blocked and clear paths, partly unknown tubes.
        assert!(
            checked[1] > 50 && checked[0] - checked[1] > 50 && checked[2] > 100,
            "{checked:?}"
        );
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
