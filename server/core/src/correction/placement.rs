//! Where one vehicle's keyframes go in the map: its registration alignment, overridden
//! by every correction sent since, the newest that covers a stamp winning.

use crate::correction::NavCorrection;
use crate::geometry::Transform;

/// One vehicle's corrections, compacted: a correction wholly overridden by a newer one
/// is dropped, so what is kept grows with the corrections that still decide a stamp.
#[derive(Debug, Clone, PartialEq)]
pub struct VehiclePlacement {
    /// `(order, from, T_map_odom)`, `from` strictly increasing (and so `order` too).
    alignments: Vec<(u64, f64, Transform)>,
    /// `(order, trajectory)` in the order they came.
    trajectories: Vec<(u64, NavCorrection)>,
    next: u64,
}

impl VehiclePlacement {
    /// A vehicle registered with `alignment` (`T_map_odom` for its whole run).
    pub fn new(alignment: Transform) -> Self {
        Self {
            alignments: vec![(0, f64::NEG_INFINITY, alignment)],
            trajectories: Vec::new(),
            next: 1,
        }
    }

    /// Takes a correction (validated) as the newest.
    pub fn add(&mut self, correction: NavCorrection) {
        let order = self.next;
        self.next += 1;
        let (first, last) = correction.range();
        // A trajectory inside the new correction's range is overridden wherever it applied.
        self.trajectories.retain(|(_, t)| {
            let (a, b) = t.range();
            !(first <= a && b <= last)
        });
        match correction {
            NavCorrection::Alignment { from, t_map_odom } => {
                self.alignments.retain(|&(_, f, _)| f < from);
                self.alignments.push((order, from, t_map_odom));
            }
            trajectory @ NavCorrection::Trajectory(_) => self.trajectories.push((order, trajectory)),
        }
    }

    /// Where a keyframe stamped `stamp`, whose vehicle sent `odom_pose`, is now.
    pub fn place(&self, stamp: f64, odom_pose: &Transform) -> Transform {
        let k = self.alignments.partition_point(|&(_, from, _)| from <= stamp);
        // The registration alignment covers everything unless overridden at −∞.
        let (order, _, t_map_odom) = self.alignments[k.max(1) - 1];
        let newer_trajectory = self
            .trajectories
            .iter()
            .rev()
            .take_while(|(o, _)| *o > order)
            .find(|(_, t)| t.covers(stamp));
        match newer_trajectory {
            Some((_, t)) => t.place(stamp, odom_pose),
            None => t_map_odom * odom_pose,
        }
    }

    /// Corrections it keeps (the registration alignment counts as one).
    pub fn kept(&self) -> usize {
        self.alignments.len() + self.trajectories.len()
    }

    /// Its state, oldest first, to store and restore: the kept corrections.
    pub fn corrections(&self) -> Vec<NavCorrection> {
        let mut all: Vec<(u64, NavCorrection)> = self
            .alignments
            .iter()
            .map(|&(o, from, t_map_odom)| (o, NavCorrection::Alignment { from, t_map_odom }))
            .chain(self.trajectories.iter().cloned())
            .collect();
        all.sort_by_key(|(o, _)| *o);
        all.into_iter().map(|(_, c)| c).collect()
    }

    /// The placement [`Self::corrections`] described: the first must be an alignment from
    /// −∞ (what [`Self::new`] starts with); the rest are added in order.
    pub fn from_corrections(corrections: Vec<NavCorrection>) -> Option<Self> {
        let mut it = corrections.into_iter();
        let Some(NavCorrection::Alignment { from, t_map_odom }) = it.next() else {
            return None;
        };
        if from != f64::NEG_INFINITY {
            return None;
        }
        let mut placement = Self::new(t_map_odom);
        for c in it {
            placement.add(c);
        }
        Some(placement)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::transform_from_xyz_rpy;

    fn shift(x: f64) -> Transform {
        transform_from_xyz_rpy([x, 0.0, 0.0], [0.0, 0.0, 0.0])
    }

    /// The newest correction covering a stamp decides it; older ones decide the rest.
    #[test]
    fn the_newest_covering_correction_places_a_keyframe() {
        let odom = transform_from_xyz_rpy([0.0, 1.0, 0.0], [0.0, 0.0, 0.3]);
        let mut p = VehiclePlacement::new(shift(10.0));
        let x = |p: &VehiclePlacement, t: f64| p.place(t, &odom).translation.vector.x;
        assert_eq!(x(&p, 5.0), 10.0);
        p.add(NavCorrection::Trajectory(vec![
            (2.0, shift(1.0)),
            (4.0, shift(3.0)),
        ]));
        assert_eq!((x(&p, 1.9), x(&p, 3.0), x(&p, 4.1)), (10.0, 2.0, 10.0));
        p.add(NavCorrection::Alignment {
            from: 3.5,
            t_map_odom: shift(20.0),
        });
        assert_eq!(
            (x(&p, 3.0), x(&p, 3.5), x(&p, 9.0), x(&p, 1.0)),
            (2.0, 20.0, 20.0, 10.0)
        );
        p.add(NavCorrection::Trajectory(vec![
            (3.0, shift(5.0)),
            (8.0, shift(5.0)),
        ]));
        assert_eq!((x(&p, 2.5), x(&p, 3.7), x(&p, 8.5)), (1.5, 5.0, 20.0));
        // An alignment for the whole run overrides everything before it.
        p.add(NavCorrection::Alignment {
            from: f64::NEG_INFINITY,
            t_map_odom: shift(-1.0),
        });
        assert_eq!(p.kept(), 1);
        assert!([0.0, 3.0, 3.7, 9.0].iter().all(|&t| x(&p, t) == -1.0));
    }

    #[test]
    fn overridden_corrections_are_dropped_and_the_state_round_trips() {
        let mut p = VehiclePlacement::new(shift(0.0));
        // A back end that republishes its whole path: each covers the last.
        for n in 1..50 {
            let poses = (0..n).map(|i| (f64::from(i), shift(f64::from(i)))).collect();
            p.add(NavCorrection::Trajectory(poses));
        }
        // Localisation's map → odom at 10 Hz.
        for i in 0..100 {
            p.add(NavCorrection::Alignment {
                from: 50.0 + f64::from(i) * 0.1,
                t_map_odom: shift(f64::from(i)),
            });
        }
        assert_eq!(p.kept(), 1 + 1 + 100);
        let restored = VehiclePlacement::from_corrections(p.corrections()).unwrap();
        for t in [-1.0, 0.5, 30.2, 48.0, 50.0, 55.55, 70.0] {
            assert_eq!(
                restored.place(t, &shift(0.25)),
                p.place(t, &shift(0.25)),
                "t = {t}"
            );
        }
        assert!(VehiclePlacement::from_corrections(vec![]).is_none());
    }
}
