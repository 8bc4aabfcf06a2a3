//! The map for Foxglove: an MCAP file, every message JSON-encoded with Foxglove's schema
//! names, on these topics:
//! - `/seamap/voxels`: one `foxglove.SceneUpdate`, the occupied voxels as cubes coloured
//!   by the height map (as PLY exports them);
//! - `/seamap/occupied`: one `foxglove.PointCloud`, their centres with the
//!   occupancy probability (float32 `x`, `y`, `z`, `probability`);
//! - `/tf`: each vehicle's keyframe poses as `foxglove.FrameTransform`s from `map` to the
//!   vehicle's id, at their stamps.
//!
//! The map's messages are stamped with the newest keyframe's time (0 without any).

use std::collections::BTreeMap;
use std::io::{self, Write};

use crate::formats::foxglove_messages::{
    FoxgloveSchema, frame_transform, nanoseconds, point_cloud, scene_update,
};
use crate::geometry::Transform;
use crate::mapping::{OccupancyMap, OccupiedVoxels};

/// One vehicle's poses, `T_map_vehicle` at their stamps, oldest first.
#[derive(Debug, Clone, Copy)]
pub struct VehicleTrack<'a> {
    /// The vehicle's id: its frame's name.
    pub vehicle: &'a str,
    /// `(stamp, pose)`.
    pub poses: &'a [(f64, Transform)],
}

/// Writes the map and the vehicles' tracks.
pub fn write(out: &mut impl Write, map: &dyn OccupancyMap, tracks: &[VehicleTrack<'_>]) -> io::Result<()> {
    let failed = |e: mcap::McapError| io::Error::other(format!("MCAP: {e}"));
    let mut buffer = io::Cursor::new(Vec::new());
    let mut writer = mcap::Writer::new(&mut buffer).map_err(failed)?;
    let no_metadata = BTreeMap::new();
    let mut channel = |schema: FoxgloveSchema, topic: &str| -> io::Result<u16> {
        let schema = writer
            .add_schema(
                schema.name(),
                "jsonschema",
                schema.json_schema().to_string().as_bytes(),
            )
            .map_err(failed)?;
        writer
            .add_channel(schema, topic, "json", &no_metadata)
            .map_err(failed)
    };
    let voxels_topic = channel(FoxgloveSchema::SceneUpdate, "/seamap/voxels")?;
    let cloud_topic = channel(FoxgloveSchema::PointCloud, "/seamap/occupied")?;
    let tf_topic = channel(FoxgloveSchema::FrameTransform, "/tf")?;

    let newest = tracks
        .iter()
        .filter_map(|t| t.poses.last().map(|(stamp, _)| *stamp))
        .fold(0.0, f64::max);
    let occupied = OccupiedVoxels::of(map);

    let mut sequence = 0;
    let mut put = |channel_id: u16, stamp: f64, message: &serde_json::Value| -> io::Result<()> {
        sequence += 1;
        let ns = nanoseconds(stamp);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: ns,
            publish_time: ns,
        };
        writer
            .write_to_known_channel(&header, message.to_string().as_bytes())
            .map_err(failed)
    };
    put(voxels_topic, newest, &scene_update(&occupied, newest, "map"))?;
    put(cloud_topic, newest, &point_cloud(&occupied, newest, "map"))?;
    for track in tracks {
        for (stamp, pose) in track.poses {
            put(
                tf_topic,
                *stamp,
                &frame_transform(*stamp, "map", track.vehicle, pose),
            )?;
        }
    }
    writer.finish().map_err(failed)?;
    drop(writer);
    out.write_all(buffer.get_ref())
}
