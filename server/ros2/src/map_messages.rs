//! seamap's map as ROS 2 messages: `octomap_msgs/Octomap` (binary, id `OcTree`, as
//! octomap_server publishes it, so RViz's OctoMap plugin and OctoMap-based planners read
//! it) and a `sensor_msgs/PointCloud2` of the occupied voxels' centres with their
//! occupancy probability.

use seamap_core::geometry::Point;

use crate::msg::{Header, Octomap, PointCloud2, PointField, Time};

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
