//! seamap's map as ROS 2 messages: `octomap_msgs/Octomap` (binary, id `OcTree`, as
//! octomap_server publishes it, so RViz's OctoMap plugin and OctoMap-based planners read
//! it), a `sensor_msgs/PointCloud2` of the occupied voxels' centres with their
//! occupancy probability, and a depth band as `nav_msgs/OccupancyGrid` with map_server's
//! trinary values.

use seamap_core::geometry::Point;
use seamap_core::mapping::{CellClass, OccupancyGrid as Grid};

use crate::msg::{Header, MapMetaData, OccupancyGrid, Octomap, PointCloud2, PointField, Pose, Time, Vector3};

/// map_server's trinary values, what Nav2's static layer reads (lethal at 100).
pub const OCCUPIED: i8 = 100;
/// A free cell.
pub const FREE: i8 = 0;
/// A cell nothing is known of.
pub const UNKNOWN: i8 = -1;

/// A depth band's grid (`seamap_core::mapping::occupancy_grid`) as map_server publishes
/// maps: each cell 100 (a voxel of its column occupied), 0 (all observed voxels free) or
/// −1 (unknown); cell (0, 0)'s outer corner at the band's lowest voxel centre's height.
pub fn occupancy_grid(stamp: Time, frame_id: &str, grid: &Grid) -> OccupancyGrid {
    OccupancyGrid {
        header: Header {
            stamp,
            frame_id: frame_id.into(),
        },
        info: MapMetaData {
            map_load_time: stamp,
            resolution: grid.resolution as f32,
            width: grid.width,
            height: grid.height,
            origin: Pose {
                position: Vector3 {
                    x: grid.origin[0],
                    y: grid.origin[1],
                    z: grid.z_range[0],
                },
                ..Pose::default()
            },
        },
        data: grid
            .classes
            .iter()
            .map(|class| match class {
                CellClass::Occupied => OCCUPIED,
                CellClass::Free => FREE,
                CellClass::Unknown => UNKNOWN,
            })
            .collect(),
    }
}

/// An OctoMap message of a tree's binary data (OctoMap's `writeBinaryData`).
pub fn octomap(stamp: Time, frame_id: &str, resolution: f64, data: Vec<u8>) -> Octomap {
    Octomap {
        header: Header {
            stamp,
            frame_id: frame_id.into(),
        },
        binary: true,
        id: "OcTree".into(),
        resolution,
        data,
    }
}

/// An unordered cloud: per point `x`, `y`, `z` (metres, map frame) and `probability`,
/// four little-endian float32 fields, 16 bytes a point.
pub fn occupied_cloud(stamp: Time, frame_id: &str, voxels: &[(Point, f64)]) -> PointCloud2 {
    xyz_cloud(
        stamp,
        frame_id,
        "probability",
        voxels.iter().map(|(p, probability)| (*p, *probability as f32)),
    )
}

/// A slice of the clearance field as nvblox publishes one: per point `x`, `y`, `z`
/// (a voxel centre, metres, map frame) and `distance` (metres to the nearest obstacle,
/// +∞ beyond the field's reach), four little-endian float32 fields.
pub fn distance_slice(stamp: Time, frame_id: &str, points: &[(Point, Option<f64>)]) -> PointCloud2 {
    xyz_cloud(
        stamp,
        frame_id,
        "distance",
        points
            .iter()
            .map(|(p, d)| (*p, d.map_or(f32::INFINITY, |d| d as f32))),
    )
}

/// An unordered cloud of float32 `x`, `y`, `z` and one more float32 field, `value`.
fn xyz_cloud(
    stamp: Time,
    frame_id: &str,
    value: &str,
    points: impl ExactSizeIterator<Item = (Point, f32)>,
) -> PointCloud2 {
    let field = |name: &str, offset: u32| PointField {
        name: name.into(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    let width = u32::try_from(points.len()).expect("fewer than 2^32 points");
    let mut data = Vec::with_capacity(points.len() * 16);
    for (p, v) in points {
        for c in [p.x as f32, p.y as f32, p.z as f32, v] {
            data.extend_from_slice(&c.to_le_bytes());
        }
    }
    PointCloud2 {
        header: Header {
            stamp,
            frame_id: frame_id.into(),
        },
        height: 1,
        width,
        fields: vec![field("x", 0), field("y", 4), field("z", 8), field(value, 12)],
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * width,
        data,
        is_dense: true,
    }
}
