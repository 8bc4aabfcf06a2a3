//! 3-D DDA voxel traversal (Amanatides & Woo 1987): every voxel a segment crosses, in
//! order, stepping integer keys only.

use nalgebra::Vector3;

use crate::geometry::Point;
use crate::mapping::{VoxelGrid, VoxelKey};

/// Walks the voxels of the segment from `origin` along unit `dir` up to `length` metres.
#[derive(Debug, Clone)]
pub(crate) struct RayWalk {
    key: VoxelKey,
    step: [i32; 3],
    /// Ray parameter (metres) at which the next boundary of each axis is crossed.
    t_max: [f64; 3],
    /// Metres between boundaries of each axis.
    t_delta: [f64; 3],
    /// Where the current voxel was entered, metres.
    t: f64,
    length: f64,
    done: bool,
}

impl RayWalk {
    /// `None` when the origin is outside the grid's key range.
    pub fn new(grid: &VoxelGrid, origin: &Point, dir: &Vector3<f64>, length: f64) -> Option<Self> {
        let key = grid.pos_to_key(origin)?;
        let res = grid.resolution();
        let mut step = [0; 3];
        let mut t_max = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        let k = [key.x, key.y, key.z];
        for a in 0..3 {
            if dir[a] > 0.0 {
                step[a] = 1;
                t_max[a] = ((f64::from(k[a]) + 1.0) * res - origin[a]) / dir[a];
                t_delta[a] = res / dir[a];
            } else if dir[a] < 0.0 {
                step[a] = -1;
                t_max[a] = (f64::from(k[a]) * res - origin[a]) / dir[a];
                t_delta[a] = -res / dir[a];
            }
        }
        Some(Self {
            key,
            step,
            t_max,
            t_delta,
            t: 0.0,
            length,
            done: false,
        })
    }
}

impl Iterator for RayWalk {
    /// A voxel and the distance along the ray where the ray enters it (0 for the first).
    type Item = (VoxelKey, f64);

    fn next(&mut self) -> Option<Self::Item> {
        // A voxel entered exactly at the end of the segment is not crossed.
        if self.done || (self.t > 0.0 && self.t >= self.length) {
            return None;
        }
        let out = (self.key, self.t);
        let a = if self.t_max[0] < self.t_max[1] {
            if self.t_max[0] < self.t_max[2] { 0 } else { 2 }
        } else if self.t_max[1] < self.t_max[2] {
            1
        } else {
            2
        };
        if !self.t_max[a].is_finite() {
            self.done = true;
        } else {
            self.t = self.t_max[a];
            self.t_max[a] += self.t_delta[a];
            match a {
                0 => self.key.x += self.step[0],
                1 => self.key.y += self.step[1],
                _ => self.key.z += self.step[2],
            }
            if self.key.x.abs() > crate::mapping::keys::MAX_KEY
                || self.key.y.abs() > crate::mapping::keys::MAX_KEY
                || self.key.z.abs() > crate::mapping::keys::MAX_KEY
            {
                self.done = true;
            }
        }
        Some(out)
    }
}

/// The voxels from the one holding `origin` up to, but not including, the one holding
/// `end` (OctoMap's `computeRayKeys`). Empty when both are in one voxel.
pub(crate) fn keys_between(grid: &VoxelGrid, origin: &Point, end: &Point) -> Vec<VoxelKey> {
    let (Some(end_key), Some(_)) = (grid.pos_to_key(end), grid.pos_to_key(origin)) else {
        return Vec::new();
    };
    let d = end - origin;
    let length = d.norm();
    if length == 0.0 {
        return Vec::new();
    }
    let Some(walk) = RayWalk::new(grid, origin, &(d / length), length) else {
        return Vec::new();
    };
    walk.map(|(k, _)| k).take_while(|k| *k != end_key).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walks_an_axis_ray_voxel_by_voxel() {
        let g = VoxelGrid::new(0.1);
        let keys = keys_between(&g, &Point::new(0.05, 0.05, 0.05), &Point::new(0.45, 0.05, 0.05));
        assert_eq!(keys, (0..4).map(|x| VoxelKey::new(x, 0, 0)).collect::<Vec<_>>());
        let back = keys_between(&g, &Point::new(0.05, 0.05, 0.05), &Point::new(-0.25, 0.05, 0.05));
        assert_eq!(
            back,
            vec![
                VoxelKey::new(0, 0, 0),
                VoxelKey::new(-1, 0, 0),
                VoxelKey::new(-2, 0, 0)
            ]
        );
    }

    #[test]
    fn a_diagonal_ray_crosses_face_adjacent_voxels_only() {
        let g = VoxelGrid::new(0.1);
        let keys = keys_between(&g, &Point::new(0.01, 0.02, 0.03), &Point::new(0.93, 0.57, 0.35));
        for w in keys.windows(2) {
            let d = (w[1].x - w[0].x).abs() + (w[1].y - w[0].y).abs() + (w[1].z - w[0].z).abs();
            assert_eq!(d, 1, "{:?} → {:?}", w[0], w[1]);
        }
        // From key (0,0,0) to (9,5,3): 9 + 5 + 3 steps, the end voxel excluded.
        assert_eq!(keys.len(), 17);
        assert_eq!(keys[0], VoxelKey::new(0, 0, 0));
    }
}
