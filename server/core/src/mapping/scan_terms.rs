//! What one scan adds to a map, voxel by voxel, and the changes made of it.
//!
//! Both map families are sums of per-scan terms — the GP backends fuse each expert's
//! prediction into a voxel by the BCM in information form (`mapping/bcm.rs`), log-odds
//! counts hits and misses — and a scan's terms depend on the scan and the map's
//! parameters only, never on what the map holds. So the terms can be computed away from
//! the map (without its lock), and a scan can be taken out exactly: subtracting its terms
//! leaves the bits of a map that never had it. Re-integrating a keyframe at a corrected
//! pose is one change set: its terms at the old pose out, at the new pose in.

use crate::mapping::bcm::BcmTerm;
use crate::mapping::{MapEdit, VoxelGrid, VoxelKey};

/// A scan's terms for one map (made by [`super::OccupancyMap::terms`] of that map).
#[derive(Debug, Clone, PartialEq)]
pub struct ScanTerms {
    pub(crate) terms: Terms,
    /// Training points (GP) or rays (log-odds) used.
    pub(crate) samples: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Terms {
    /// One BCM term per expert prediction, in the order they are fused.
    Gp(Vec<(VoxelKey, BcmTerm)>),
    /// Voxels the rays crossed (a miss each) and ended in (a hit each), disjoint, sorted.
    LogOdds {
        free: Vec<VoxelKey>,
        occupied: Vec<VoxelKey>,
    },
}

impl ScanTerms {
    /// Voxel terms it holds.
    pub fn len(&self) -> usize {
        match &self.terms {
            Terms::Gp(terms) => terms.len(),
            Terms::LogOdds { free, occupied } => free.len() + occupied.len(),
        }
    }

    /// Whether it holds no term.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Training points (GP) or rays (log-odds) it was made from.
    pub fn samples(&self) -> usize {
        self.samples
    }
}

/// Whether terms go into the map or come out of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TermSign {
    /// Fold the scan in.
    Add,
    /// Take out a scan folded in before, with the very terms it was folded in with.
    Remove,
}

/// One scan's terms going into or out of a map.
#[derive(Debug, Clone, Copy)]
pub struct TermChange<'a> {
    /// The terms.
    pub terms: &'a ScanTerms,
    /// In or out.
    pub sign: TermSign,
    /// Edits made after the scan was mapped: the voxels they forgot hold nothing of it,
    /// so its terms there are skipped, going in or out.
    pub later_edits: &'a [MapEdit],
}

impl<'a> TermChange<'a> {
    /// The terms of a scan mapped now.
    pub fn add(terms: &'a ScanTerms) -> Self {
        Self {
            terms,
            sign: TermSign::Add,
            later_edits: &[],
        }
    }

    /// Whether a later edit forgot this voxel.
    #[inline]
    pub(crate) fn skips(&self, grid: &VoxelGrid, key: VoxelKey) -> bool {
        !self.later_edits.is_empty() && self.later_edits.iter().any(|e| e.forgets(grid, key))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Point, Transform, transform_from_xyz_rpy};
    use crate::mapping::{Backend, OccupancyMap, Scan, ScanPoint, StateCounts, new_map};
    use crate::rng::SeededRng;

    const BACKENDS: [Backend; 3] = [Backend::Gpc, Backend::Gp, Backend::LogOdds];

    /// A keyframe's points in the vehicle frame: a patch of wall ahead with mixed noise.
    fn keyframe(rng: &mut SeededRng) -> Scan {
        let points = (0..250)
            .map(|_| ScanPoint {
                position: Point::new(
                    1.0 + 0.6 * rng.uniform(),
                    rng.uniform() * 0.8 - 0.4,
                    rng.uniform() * 0.6 - 0.3,
                ),
                noise_var: [0.05, 1.0, 2.0][(rng.next_u64() % 3) as usize],
            })
            .collect();
        Scan {
            origin: Point::new(0.1, 0.0, 0.05),
            points,
        }
    }

    fn placed(scan: &Scan, pose: &Transform) -> Scan {
        Scan {
            origin: pose * scan.origin,
            points: scan
                .points
                .iter()
                .map(|p| ScanPoint {
                    position: pose * p.position,
                    noise_var: p.noise_var,
                })
                .collect(),
        }
    }

    fn random_pose(rng: &mut SeededRng) -> Transform {
        transform_from_xyz_rpy(
            [rng.uniform() * 0.3, rng.uniform() * 0.3, rng.uniform() * 0.1],
            [0.0, 0.0, rng.uniform() * 0.4 - 0.2],
        )
    }

    /// What must agree: every cell's raw sums, bit for bit, and the kept state counts.
    fn assert_same(a: &dyn OccupancyMap, b: &dyn OccupancyMap, what: &str) {
        let cells = |m: &dyn OccupancyMap| match m.snapshot() {
            crate::mapping::MapSnapshot::Gp { cells, .. } => format!("{cells:?}"),
            crate::mapping::MapSnapshot::LogOdds { cells, .. } => format!("{cells:?}"),
        };
        assert_eq!(a.known_count(), b.known_count(), "{what}: known voxels");
        assert!(cells(a) == cells(b), "{what}: cells differ");
        assert_eq!(a.state_counts(), b.state_counts(), "{what}: state counts");
        assert_eq!(a.state_counts(), StateCounts::walked(a), "{what}: kept counts");
    }

    /// Keyframes moved to new poses, one change set each way, leave the map a from-scratch
    /// build over the new poses gives; moved back, the original; a keyframe taken out,
    /// the map without it — bit for bit, for every backend.
    #[test]
    fn re_integrated_keyframes_give_the_from_scratch_map_exactly() {
        for backend in BACKENDS {
            let mut rng = SeededRng::new(5);
            let frames: Vec<Scan> = (0..6).map(|_| keyframe(&mut rng)).collect();
            let old: Vec<Transform> = (0..6).map(|_| random_pose(&mut rng)).collect();
            let mut new = old.clone();
            for i in [1, 4] {
                new[i] = random_pose(&mut rng);
            }
            let build = |poses: &[Transform], skip: Option<usize>| {
                let mut map = new_map(backend, "tank").unwrap();
                for (i, (f, p)) in frames.iter().zip(poses).enumerate() {
                    if Some(i) != skip {
                        map.insert(&placed(f, p)).unwrap();
                    }
                }
                map
            };
            let mut map = build(&old, None);
            let terms = |map: &dyn OccupancyMap, poses: &[Transform], i: usize| {
                map.terms(&placed(&frames[i], &poses[i])).unwrap()
            };
            let (out, inn): (Vec<_>, Vec<_>) = [1, 4]
                .iter()
                .map(|&i| (terms(map.as_ref(), &old, i), terms(map.as_ref(), &new, i)))
                .unzip();
            let moves: Vec<TermChange> = out
                .iter()
                .map(|t| TermChange {
                    terms: t,
                    sign: TermSign::Remove,
                    later_edits: &[],
                })
                .chain(inn.iter().map(TermChange::add))
                .collect();
            let version = map.version();
            let report = map.apply(&moves);
            assert_eq!(report.version, version + 1, "{backend:?}: one version step");
            assert_same(
                map.as_ref(),
                build(&new, None).as_ref(),
                &format!("{backend:?} moved"),
            );
            let back: Vec<TermChange> = inn
                .iter()
                .map(|t| TermChange {
                    terms: t,
                    sign: TermSign::Remove,
                    later_edits: &[],
                })
                .chain(out.iter().map(TermChange::add))
                .collect();
            map.apply(&back);
            assert_same(
                map.as_ref(),
                build(&old, None).as_ref(),
                &format!("{backend:?} back"),
            );
            map.apply(&[TermChange {
                terms: &out[1],
                sign: TermSign::Remove,
                later_edits: &[],
            }]);
            assert_same(
                map.as_ref(),
                build(&old, Some(4)).as_ref(),
                &format!("{backend:?} without 4"),
            );
        }
    }

    /// An edit forgets what keyframes before it put in its box: moving one of them leaves
    /// the box as the edit left it plus what later keyframes put there — the map a build
    /// over the new poses, with the edit in its place, gives.
    #[test]
    fn keyframes_before_an_edit_move_outside_the_box_it_cleared() {
        for backend in BACKENDS {
            let mut rng = SeededRng::new(9);
            let frames: Vec<Scan> = (0..4).map(|_| keyframe(&mut rng)).collect();
            let old: Vec<Transform> = (0..4).map(|_| random_pose(&mut rng)).collect();
            let mut new = old.clone();
            new[0] = random_pose(&mut rng);
            let edit = MapEdit::ClearBox {
                min: Point::new(1.1, -0.2, -0.5),
                max: Point::new(1.5, 0.3, 0.5),
            };
            let build = |poses: &[Transform]| {
                let mut map = new_map(backend, "tank").unwrap();
                for (i, (f, p)) in frames.iter().zip(poses).enumerate() {
                    if i == 2 {
                        edit.apply(map.as_mut()).unwrap();
                    }
                    map.insert(&placed(f, p)).unwrap();
                }
                map
            };
            let mut map = build(&old);
            let out = map.terms(&placed(&frames[0], &old[0])).unwrap();
            let inn = map.terms(&placed(&frames[0], &new[0])).unwrap();
            let later = [edit];
            map.apply(&[
                TermChange {
                    terms: &out,
                    sign: TermSign::Remove,
                    later_edits: &later,
                },
                TermChange {
                    terms: &inn,
                    sign: TermSign::Add,
                    later_edits: &later,
                },
            ]);
            assert_same(map.as_ref(), build(&new).as_ref(), &format!("{backend:?}"));
        }
    }
}
