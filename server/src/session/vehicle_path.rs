//! Where a vehicle has been: the pose of each of its keyframes, map frame, kept to a bound
//! by thinning (every other one is dropped when it is full, so a long dive keeps its
//! whole shape at a coarser spacing), and the newest pose it reported. What the viewer
//! draws; a session recovered from a snapshot has the path since that snapshot.

use seamap_core::geometry::Transform;

/// Keyframe poses kept at most.
const MAX_KEYFRAMES: usize = 4096;

/// A vehicle's path.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VehiclePath {
    /// `(stamp, T_map_vehicle)` of keyframes, oldest first, thinned.
    pub keyframes: Vec<(f64, Transform)>,
    /// Every how many keyframes one is kept.
    pub spacing: u64,
    /// Keyframes seen since the last one kept.
    skipped: u64,
    /// The newest pose, `T_map_vehicle`, and its stamp.
    pub latest: Option<(f64, Transform)>,
}

impl VehiclePath {
    /// A keyframe's pose.
    pub fn add_keyframe(&mut self, stamp: f64, pose: &Transform) {
        self.spacing = self.spacing.max(1);
        self.skipped += 1;
        if self.skipped < self.spacing {
            return;
        }
        self.skipped = 0;
        self.keyframes.push((stamp, *pose));
        if self.keyframes.len() >= MAX_KEYFRAMES {
            // Every other one, counted from the newest; the first stays, where it began.
            let last = self.keyframes.len() - 1;
            let mut k = 0;
            self.keyframes.retain(|_| {
                k += 1;
                k == 1 || (k - 1) % 2 == last % 2
            });
            self.spacing *= 2;
        }
    }

    /// A pose the vehicle reported (newer stamps replace older ones).
    pub fn add_pose(&mut self, stamp: f64, pose: &Transform) {
        if self.latest.is_none_or(|(t, _)| stamp >= t) {
            self.latest = Some((stamp, *pose));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_path_is_thinned_to_its_bound_and_keeps_its_ends() {
        let mut path = VehiclePath::default();
        for k in 0..20_000 {
            let t = f64::from(k);
            path.add_keyframe(t, &Transform::translation(t, 0.0, 0.0));
        }
        assert!(path.keyframes.len() < MAX_KEYFRAMES, "{}", path.keyframes.len());
        assert!(path.keyframes.len() > MAX_KEYFRAMES / 4);
        assert_eq!(path.keyframes[0].0, 0.0);
        assert!(path.keyframes.last().unwrap().0 > 20_000.0 - path.spacing as f64);
        let gaps: Vec<f64> = path
            .keyframes
            .windows(2)
            .skip(1)
            .map(|w| w[1].0 - w[0].0)
            .collect();
        assert!(
            gaps.iter().all(|g| *g == path.spacing as f64),
            "evenly thinned: {gaps:?}"
        );
    }

    #[test]
    fn the_newest_pose_wins() {
        let mut path = VehiclePath::default();
        path.add_pose(2.0, &Transform::translation(2.0, 0.0, 0.0));
        path.add_pose(1.0, &Transform::translation(1.0, 0.0, 0.0));
        assert_eq!(path.latest.unwrap().0, 2.0);
    }
}
