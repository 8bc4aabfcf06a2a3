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

use base64::Engine;
use serde_json::{Value, json};

use crate::formats::ply::height_colour;
use crate::geometry::Transform;
use crate::mapping::{OccupancyMap, StateFilter, voxels_sorted};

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
    let mut channel = |name: &str, topic: &str, schema: &Value| -> io::Result<u16> {
        let schema = writer
            .add_schema(name, "jsonschema", schema.to_string().as_bytes())
            .map_err(failed)?;
        writer
            .add_channel(schema, topic, "json", &no_metadata)
            .map_err(failed)
    };
    let voxels_topic = channel("foxglove.SceneUpdate", "/seamap/voxels", &scene_update_schema())?;
    let cloud_topic = channel("foxglove.PointCloud", "/seamap/occupied", &point_cloud_schema())?;
    let tf_topic = channel("foxglove.FrameTransform", "/tf", &frame_transform_schema())?;

    let newest = tracks
        .iter()
        .filter_map(|t| t.poses.last().map(|(stamp, _)| *stamp))
        .fold(0.0, f64::max);
    let occupied = voxels_sorted(map, StateFilter::OCCUPIED);
    let grid = map.grid();
    let centres: Vec<_> = occupied.iter().map(|(k, e)| (grid.key_to_pos(*k), e)).collect();
    let (lo, hi) = centres
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (c, _)| {
            (lo.min(c.z), hi.max(c.z))
        });
    let edge = grid.resolution();
    let cubes: Vec<Value> = centres
        .iter()
        .map(|(c, _)| {
            let [r, g, b] = height_colour(c.z, lo, hi);
            json!({
                "pose": { "position": { "x": c.x, "y": c.y, "z": c.z }, "orientation": { "x": 0, "y": 0, "z": 0, "w": 1 } },
                "size": { "x": edge, "y": edge, "z": edge },
                "color": { "r": f64::from(r) / 255.0, "g": f64::from(g) / 255.0, "b": f64::from(b) / 255.0, "a": 1 },
            })
        })
        .collect();
    let scene = json!({
        "deletions": [],
        "entities": [{
            "timestamp": time(newest), "frame_id": "map", "id": "occupied", "lifetime": time(0.0),
            "frame_locked": false, "metadata": [], "arrows": [], "cubes": cubes, "spheres": [],
            "cylinders": [], "lines": [], "triangles": [], "texts": [], "models": [],
        }],
    });
    let mut points = Vec::with_capacity(16 * centres.len());
    for (c, e) in &centres {
        for v in [c.x, c.y, c.z, e.probability] {
            points.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    // Foxglove's NumericType: 7 is FLOAT32.
    let field = |name: &str, offset: u32| json!({ "name": name, "offset": offset, "type": 7 });
    let cloud = json!({
        "timestamp": time(newest), "frame_id": "map",
        "pose": { "position": { "x": 0, "y": 0, "z": 0 }, "orientation": { "x": 0, "y": 0, "z": 0, "w": 1 } },
        "point_stride": 16,
        "fields": [field("x", 0), field("y", 4), field("z", 8), field("probability", 12)],
        "data": base64::engine::general_purpose::STANDARD.encode(&points),
    });

    let mut sequence = 0;
    let mut put = |channel_id: u16, stamp: f64, message: &Value| -> io::Result<()> {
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
    put(voxels_topic, newest, &scene)?;
    put(cloud_topic, newest, &cloud)?;
    for track in tracks {
        for (stamp, pose) in track.poses {
            let t = pose.translation.vector;
            let q = pose.rotation.quaternion();
            let transform = json!({
                "timestamp": time(*stamp), "parent_frame_id": "map", "child_frame_id": track.vehicle,
                "translation": { "x": t.x, "y": t.y, "z": t.z },
                "rotation": { "x": q.i, "y": q.j, "z": q.k, "w": q.w },
            });
            put(tf_topic, *stamp, &transform)?;
        }
    }
    writer.finish().map_err(failed)?;
    drop(writer);
    out.write_all(buffer.get_ref())
}

fn nanoseconds(stamp: f64) -> u64 {
    (stamp.max(0.0) * 1e9).round() as u64
}

/// Foxglove's `time`: whole seconds and nanoseconds.
fn time(stamp: f64) -> Value {
    let ns = nanoseconds(stamp);
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

// The JSON schemas name the fields these files use (Foxglove's message schemas).

fn vector3() -> Value {
    json!({ "type": "object", "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } } })
}

fn quaternion() -> Value {
    json!({ "type": "object", "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" }, "w": { "type": "number" } } })
}

fn time_schema() -> Value {
    json!({ "type": "object", "properties": { "sec": { "type": "integer" }, "nsec": { "type": "integer" } } })
}

fn pose_schema() -> Value {
    json!({ "type": "object", "properties": { "position": vector3(), "orientation": quaternion() } })
}

fn scene_update_schema() -> Value {
    let colour = json!({ "type": "object", "properties": { "r": { "type": "number" }, "g": { "type": "number" }, "b": { "type": "number" }, "a": { "type": "number" } } });
    let cube = json!({ "type": "object", "properties": { "pose": pose_schema(), "size": vector3(), "color": colour } });
    json!({
        "title": "foxglove.SceneUpdate", "type": "object",
        "properties": {
            "deletions": { "type": "array", "items": { "type": "object" } },
            "entities": { "type": "array", "items": { "type": "object", "properties": {
                "timestamp": time_schema(), "frame_id": { "type": "string" }, "id": { "type": "string" },
                "lifetime": time_schema(), "frame_locked": { "type": "boolean" },
                "cubes": { "type": "array", "items": cube },
            } } },
        },
    })
}

fn point_cloud_schema() -> Value {
    json!({
        "title": "foxglove.PointCloud", "type": "object",
        "properties": {
            "timestamp": time_schema(), "frame_id": { "type": "string" }, "pose": pose_schema(),
            "point_stride": { "type": "integer" },
            "fields": { "type": "array", "items": { "type": "object", "properties": {
                "name": { "type": "string" }, "offset": { "type": "integer" }, "type": { "type": "integer" },
            } } },
            "data": { "type": "string", "contentEncoding": "base64" },
        },
    })
}

fn frame_transform_schema() -> Value {
    json!({
        "title": "foxglove.FrameTransform", "type": "object",
        "properties": {
            "timestamp": time_schema(), "parent_frame_id": { "type": "string" },
            "child_frame_id": { "type": "string" }, "translation": vector3(), "rotation": quaternion(),
        },
    })
}
