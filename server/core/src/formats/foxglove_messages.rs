//! Foxglove's message schemas, JSON-encoded: what the MCAP export writes and the live
//! Foxglove server publishes. Each builder gives the message as Foxglove's JSON encoding
//! reads it (`time` as `{sec, nsec}`, byte fields base64), and [`FoxgloveSchema`] the
//! JSON Schema a channel advertises, naming the fields these messages use.

use base64::Engine;
use serde_json::{Value, json};

use crate::formats::ply::height_colour;
use crate::geometry::Transform;
use crate::mapping::OccupiedVoxels;
use crate::sensors::{Samples, SonarPing};

/// The Foxglove schemas seamap publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FoxgloveSchema {
    /// `foxglove.SceneUpdate`: the occupied voxels as cubes.
    SceneUpdate,
    /// `foxglove.PointCloud`: the occupied centres with their probability.
    PointCloud,
    /// `foxglove.FrameTransform`: a vehicle's pose.
    FrameTransform,
    /// `foxglove.RawImage`: a sonar ping, range bins down, beams across.
    RawImage,
}

impl FoxgloveSchema {
    /// The schema's name, e.g. `foxglove.SceneUpdate`.
    pub fn name(self) -> &'static str {
        match self {
            Self::SceneUpdate => "foxglove.SceneUpdate",
            Self::PointCloud => "foxglove.PointCloud",
            Self::FrameTransform => "foxglove.FrameTransform",
            Self::RawImage => "foxglove.RawImage",
        }
    }

    /// Its JSON Schema (schema encoding `jsonschema`).
    pub fn json_schema(self) -> Value {
        match self {
            Self::SceneUpdate => scene_update_schema(),
            Self::PointCloud => point_cloud_schema(),
            Self::FrameTransform => frame_transform_schema(),
            Self::RawImage => raw_image_schema(),
        }
    }
}

/// A `foxglove.SceneUpdate` with one entity, `occupied`, in `frame_id`: a cube per
/// occupied voxel coloured by OctoMap's height map (as the PLY export colours them).
pub fn scene_update(occupied: &OccupiedVoxels, stamp: f64, frame_id: &str) -> Value {
    let centres = occupied.centres();
    let (lo, hi) = centres
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (c, _)| {
            (lo.min(c.z), hi.max(c.z))
        });
    let edge = occupied.resolution();
    let cubes: Vec<Value> = centres
        .iter()
        .map(|(c, _)| {
            let [r, g, b] = height_colour(c.z, lo, hi);
            json!({
                "pose": { "position": { "x": c.x, "y": c.y, "z": c.z }, "orientation": identity() },
                "size": { "x": edge, "y": edge, "z": edge },
                "color": { "r": f64::from(r) / 255.0, "g": f64::from(g) / 255.0, "b": f64::from(b) / 255.0, "a": 1 },
            })
        })
        .collect();
    json!({
        "deletions": [],
        "entities": [{
            "timestamp": time(stamp), "frame_id": frame_id, "id": "occupied", "lifetime": time(0.0),
            "frame_locked": false, "metadata": [], "arrows": [], "cubes": cubes, "spheres": [],
            "cylinders": [], "lines": [], "triangles": [], "texts": [], "models": [],
        }],
    })
}

/// A `foxglove.PointCloud` in `frame_id`: the occupied centres, float32 `x`, `y`, `z`,
/// `probability`.
pub fn point_cloud(occupied: &OccupiedVoxels, stamp: f64, frame_id: &str) -> Value {
    let mut points = Vec::with_capacity(16 * occupied.len());
    for (c, p) in occupied.centres() {
        for v in [c.x, c.y, c.z, *p] {
            points.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    // Foxglove's NumericType: 7 is FLOAT32.
    let field = |name: &str, offset: u32| json!({ "name": name, "offset": offset, "type": 7 });
    json!({
        "timestamp": time(stamp), "frame_id": frame_id,
        "pose": { "position": { "x": 0, "y": 0, "z": 0 }, "orientation": identity() },
        "point_stride": 16,
        "fields": [field("x", 0), field("y", 4), field("z", 8), field("probability", 12)],
        "data": base64::engine::general_purpose::STANDARD.encode(&points),
    })
}

/// A `foxglove.FrameTransform`: `pose` is `T_parent_child`.
pub fn frame_transform(stamp: f64, parent_frame_id: &str, child_frame_id: &str, pose: &Transform) -> Value {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    json!({
        "timestamp": time(stamp), "parent_frame_id": parent_frame_id, "child_frame_id": child_frame_id,
        "translation": { "x": t.x, "y": t.y, "z": t.z },
        "rotation": { "x": q.i, "y": q.j, "z": q.k, "w": q.w },
    })
}

/// A sonar ping as a `foxglove.RawImage`: one row per range bin (nearest first), one
/// column per beam in the ping's order, its samples as they came (`mono8`, `mono16`
/// little-endian, or `32FC1`).
pub fn sonar_image(ping: &SonarPing, frame_id: &str) -> Value {
    let (encoding, bytes_per_sample, data) = match ping.samples() {
        Samples::U8(v) => ("mono8", 1, v.clone()),
        Samples::U16(v) => ("mono16", 2, v.iter().flat_map(|s| s.to_le_bytes()).collect()),
        Samples::F32(v) => ("32FC1", 4, v.iter().flat_map(|s| s.to_le_bytes()).collect()),
    };
    json!({
        "timestamp": time(ping.stamp()), "frame_id": frame_id,
        "width": ping.beam_count(), "height": ping.range_count(), "encoding": encoding,
        "step": ping.beam_count() * bytes_per_sample,
        "data": base64::engine::general_purpose::STANDARD.encode(&data),
    })
}

/// Seconds as whole nanoseconds (negative stamps as 0).
pub fn nanoseconds(stamp: f64) -> u64 {
    (stamp.max(0.0) * 1e9).round() as u64
}

/// Foxglove's `time`: whole seconds and nanoseconds.
fn time(stamp: f64) -> Value {
    let ns = nanoseconds(stamp);
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn identity() -> Value {
    json!({ "x": 0, "y": 0, "z": 0, "w": 1 })
}

fn number() -> Value {
    json!({ "type": "number" })
}

fn integer() -> Value {
    json!({ "type": "integer" })
}

fn string() -> Value {
    json!({ "type": "string" })
}

fn vector3() -> Value {
    json!({ "type": "object", "properties": { "x": number(), "y": number(), "z": number() } })
}

fn quaternion() -> Value {
    json!({ "type": "object", "properties": { "x": number(), "y": number(), "z": number(), "w": number() } })
}

fn time_schema() -> Value {
    json!({ "type": "object", "properties": { "sec": integer(), "nsec": integer() } })
}

fn pose_schema() -> Value {
    json!({ "type": "object", "properties": { "position": vector3(), "orientation": quaternion() } })
}

fn bytes_schema() -> Value {
    json!({ "type": "string", "contentEncoding": "base64" })
}

fn scene_update_schema() -> Value {
    let colour = json!({ "type": "object", "properties": { "r": number(), "g": number(), "b": number(), "a": number() } });
    let cube = json!({ "type": "object", "properties": { "pose": pose_schema(), "size": vector3(), "color": colour } });
    json!({
        "title": "foxglove.SceneUpdate", "type": "object",
        "properties": {
            "deletions": { "type": "array", "items": { "type": "object" } },
            "entities": { "type": "array", "items": { "type": "object", "properties": {
                "timestamp": time_schema(), "frame_id": string(), "id": string(),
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
            "timestamp": time_schema(), "frame_id": string(), "pose": pose_schema(),
            "point_stride": integer(),
            "fields": { "type": "array", "items": { "type": "object", "properties": {
                "name": string(), "offset": integer(), "type": integer(),
            } } },
            "data": bytes_schema(),
        },
    })
}

fn frame_transform_schema() -> Value {
    json!({
        "title": "foxglove.FrameTransform", "type": "object",
        "properties": {
            "timestamp": time_schema(), "parent_frame_id": string(),
            "child_frame_id": string(), "translation": vector3(), "rotation": quaternion(),
        },
    })
}

fn raw_image_schema() -> Value {
    json!({
        "title": "foxglove.RawImage", "type": "object",
        "properties": {
            "timestamp": time_schema(), "frame_id": string(), "width": integer(), "height": integer(),
            "encoding": string(), "step": integer(), "data": bytes_schema(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::RangeAxis;

    #[test]
    fn a_sonar_image_keeps_its_samples_row_per_range_bin() {
        let samples: Vec<u16> = (0..6).map(|k| 1000 + k).collect();
        let ping = SonarPing::new(
            12.5,
            3,
            2,
            vec![-0.1, 0.1],
            RangeAxis::Uniform {
                start: 0.5,
                resolution: 0.05,
            },
            Samples::U16(samples),
        )
        .unwrap();
        let image = sonar_image(&ping, "rov/sonar");
        assert_eq!(image["width"], 2);
        assert_eq!(image["height"], 3);
        assert_eq!(image["step"], 4);
        assert_eq!(image["encoding"], "mono16");
        assert_eq!(image["timestamp"], json!({ "sec": 12, "nsec": 500_000_000 }));
        let data = base64::engine::general_purpose::STANDARD
            .decode(image["data"].as_str().unwrap())
            .unwrap();
        // Row 1 (second range bin), column 0: sample 2.
        assert_eq!(u16::from_le_bytes([data[4], data[5]]), 1002);
    }

    #[test]
    fn a_frame_transform_carries_the_pose() {
        let pose = Transform::new(
            nalgebra::Vector3::new(1.0, -2.0, 3.0),
            nalgebra::Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let message = frame_transform(1.0, "map", "rov", &pose);
        assert_eq!(message["translation"], json!({ "x": 1.0, "y": -2.0, "z": 3.0 }));
        let w = message["rotation"]["w"].as_f64().unwrap();
        let z = message["rotation"]["z"].as_f64().unwrap();
        assert!((w - z).abs() < 1e-12 && (w - 0.5f64.sqrt()).abs() < 1e-12);
    }
}
