//! Voxel keys: world positions (f64, metres, map frame) and integer voxel coordinates are
//! separate types, converted only here.

use crate::geometry::Point;

/// Integer coordinates of a voxel: `floor(position / resolution)` per axis. Keys are never
/// stepped in floating point, so a voxel has one key wherever it is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VoxelKey {
    /// x index.
    pub x: i32,
    /// y index.
    pub y: i32,
    /// z index.
    pub z: i32,
}

impl VoxelKey {
    /// A key from its indices.
    pub const fn new(x: i32, y: i32, z: i32) -> Self {
        Self { x, y, z }
    }

    /// The key `d` voxels away along each axis.
    #[inline]
    pub fn offset(self, dx: i32, dy: i32, dz: i32) -> Self {
        Self::new(self.x + dx, self.y + dy, self.z + dz)
    }

    /// The six face neighbours.
    pub fn face_neighbours(self) -> [VoxelKey; 6] {
        [
            self.offset(1, 0, 0),
            self.offset(-1, 0, 0),
            self.offset(0, 1, 0),
            self.offset(0, -1, 0),
            self.offset(0, 0, 1),
            self.offset(0, 0, -1),
        ]
    }
}

/// Positions farther than this many voxels from the origin are refused: keys stay far
/// from `i32` overflow and within OctoMap's 16-bit key space (±32768 voxels).
pub const MAX_KEY: i32 = 32_000;

/// The voxel grid of one resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoxelGrid {
    resolution: f64,
}

impl VoxelGrid {
    /// A grid of `resolution` metres (callers validate it is positive and finite).
    pub(crate) fn new(resolution: f64) -> Self {
        Self { resolution }
    }

    /// Edge length of a voxel, metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The key of the voxel containing `p`, or `None` if `p` is not finite or outside the
    /// representable region (±`MAX_KEY` voxels).
    #[inline]
    pub fn pos_to_key(&self, p: &Point) -> Option<VoxelKey> {
        let k = |v: f64| {
            let q = v / self.resolution;
            if q.is_nan() || q.abs() > f64::from(MAX_KEY) {
                return None;
            }
            // floor by truncation (one instruction; `f64::floor` is a libm call on
            // baseline x86-64), stepping down for negative non-integers.
            let t = q as i32;
            Some(if f64::from(t) > q { t - 1 } else { t })
        };
        Some(VoxelKey::new(k(p.x)?, k(p.y)?, k(p.z)?))
    }

    /// The key of the voxel containing `p`, each index clamped into ±`MAX_KEY`; `None`
    /// only when `p` is not finite.
    pub fn pos_to_key_clamped(&self, p: &Point) -> Option<VoxelKey> {
        let k = |v: f64| {
            let q = (v / self.resolution).floor();
            q.is_finite()
                .then(|| q.clamp(-f64::from(MAX_KEY), f64::from(MAX_KEY)) as i32)
        };
        Some(VoxelKey::new(k(p.x)?, k(p.y)?, k(p.z)?))
    }

    /// The centre of a voxel, metres.
    #[inline]
    pub fn key_to_pos(&self, key: VoxelKey) -> Point {
        let c = |i: i32| (f64::from(i) + 0.5) * self.resolution;
        Point::new(c(key.x), c(key.y), c(key.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_floor_and_centres_round_trip() {
        let g = VoxelGrid::new(0.025);
        assert_eq!(
            g.pos_to_key(&Point::new(0.0, 0.024, -0.001)),
            Some(VoxelKey::new(0, 0, -1))
        );
        assert_eq!(
            g.pos_to_key(&Point::new(1.0, -1.0, 0.05)),
            Some(VoxelKey::new(40, -40, 2))
        );
        let k = VoxelKey::new(-7, 3, 12);
        assert_eq!(g.pos_to_key(&g.key_to_pos(k)), Some(k));
        assert_eq!(g.pos_to_key(&Point::new(f64::NAN, 0.0, 0.0)), None);
        assert_eq!(g.pos_to_key(&Point::new(1e6, 0.0, 0.0)), None);
        assert_eq!(
            g.pos_to_key(&Point::new(-0.05, -0.0, -0.0250001)),
            Some(VoxelKey::new(-2, 0, -2))
        );
    }
}
