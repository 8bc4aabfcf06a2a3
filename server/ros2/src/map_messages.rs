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
    let field = |name: &str, offset: u32| PointField {
        name: name.into(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    let mut data = Vec::with_capacity(voxels.len() * 16);
    for (p, probability) in voxels {
        for v in [p.x, p.y, p.z, *probability] {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    let width = u32::try_from(voxels.len()).expect("fewer than 2^32 occupied voxels");
    PointCloud2 {
        header: Header {
            stamp,
            frame_id: frame_id.into(),
        },
        height: 1,
        width,
        fields: vec![
            field("x", 0),
            field("y", 4),
            field("z", 8),
            field("probability", 12),
        ],
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * width,
        data,
        is_dense: true,
    }
}
