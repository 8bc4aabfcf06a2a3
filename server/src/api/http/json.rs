//! The JSON API's request and answer shapes. Points are `[x, y, z]` arrays in metres, map
//! frame; methods are slugs (`gpc-ss-rgb`, …); states are `occupied`, `free`, `unknown`.

use std::time::UNIX_EPOCH;

use serde::Deserialize;
use serde_json::{Value, json};

use crate::session::VehiclePath;
use seamap_core::Method;
use seamap_core::geometry::{Point, Transform};
use seamap_core::mapping::{
    MapDelta, MapStats, Obstacles, OccupancyGrid, PathCheck, PointClearance, RayQuery, StateFilter,
    VoxelEstimate, VoxelState,
};
use seamap_core::sensors::{SonarMount, VehicleRig};
use seamap_core::session_data::{SessionSpec, SessionSummary, VehicleSummary};
use seamap_proto::convert::{method_to_wire, session_spec_from_wire};
use seamap_proto::v1;

/// `POST /v1/sessions`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    session_id: Option<String>,
    name: Option<String>,
    preset: Option<String>,
    method: Option<String>,
    segmentation: Option<String>,
    #[serde(default)]
    segmentation_classes: Vec<String>,
    #[serde(default)]
    map: MapJson,
    #[serde(default)]
    confidence: ConfidenceJson,
    #[serde(default)]
    retain_raw: bool,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapJson {
    resolution_m: Option<f64>,
    signal_variance: Option<f64>,
    length_scale_m: Option<f64>,
    free_threshold: Option<f64>,
    occupied_threshold: Option<f64>,
    max_range_m: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfidenceJson {
    stereo: Option<f64>,
    elevation_arc: Option<f64>,
    image_expansion: Option<f64>,
}

impl CreateSession {
    /// The id asked for and the spec: the JSON becomes the wire message the other
    /// transports carry, read by the one conversion they share.
    pub fn into_spec(self) -> Result<(Option<String>, SessionSpec), seamap_core::error::FieldError> {
        let method = match self.method.as_deref() {
            Some(slug) => method_to_wire(Method::from_slug(slug)?) as i32,
            None => v1::MapMethod::Unspecified as i32,
        };
        let wire = v1::SessionSpec {
            name: self.name.unwrap_or_default(),
            preset: self.preset.unwrap_or_default(),
            method,
            map: Some(v1::MapParameters {
                resolution_m: self.map.resolution_m,
                signal_variance: self.map.signal_variance,
                length_scale_m: self.map.length_scale_m,
                free_threshold: self.map.free_threshold,
                occupied_threshold: self.map.occupied_threshold,
                max_range_m: self.map.max_range_m,
            }),
            confidence: Some(v1::ConfidenceParameters {
                stereo: self.confidence.stereo,
                elevation_arc: self.confidence.elevation_arc,
                image_expansion: self.confidence.image_expansion,
            }),
            segmentation: self.segmentation.unwrap_or_default(),
            segmentation_classes: self.segmentation_classes,
            retain_raw: self.retain_raw,
        };
        Ok((self.session_id, session_spec_from_wire(Some(&wire))?))
    }
}

/// `POST /v1/sessions/{id}/vehicles`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegisterVehicle {
    /// The vehicle's id.
    pub vehicle_id: String,
    /// Its rig file's text.
    pub rig_toml: String,
    /// `T_map_odom` (identity when absent).
    #[serde(default)]
    pub alignment: AlignmentJson,
    /// Its ROS 2 binding's text (docs/ros2.md); absent or empty: none.
    #[serde(default)]
    pub ros2_binding_toml: String,
}

/// A rigid transform: translation `xyz` (metres) and rotation `wxyz` (unit quaternion).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignmentJson {
    #[serde(default)]
    xyz: [f64; 3],
    #[serde(default = "identity_quaternion")]
    wxyz: [f64; 4],
}

impl Default for AlignmentJson {
    fn default() -> Self {
        Self {
            xyz: [0.0; 3],
            wxyz: identity_quaternion(),
        }
    }
}

impl AlignmentJson {
    /// The transform, checked as every transform on the wire is.
    pub fn transform(&self) -> Result<Transform, seamap_core::error::FieldError> {
        let [x, y, z] = self.xyz;
        let [qw, qx, qy, qz] = self.wxyz;
        seamap_proto::convert::transform_from_wire(Some(&v1::Transform {
            x,
            y,
            z,
            qw,
            qx,
            qy,
            qz,
        }))
    }
}

/// `POST /v1/sessions/{id}/correct`: a vehicle's corrected trajectory or its new
/// alignment (exactly one).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorrectionJson {
    vehicle_id: String,
    #[serde(default)]
    trajectory: Option<Vec<StampedPoseJson>>,
    #[serde(default)]
    alignment: Option<OdomAlignmentJson>,
}

/// One pose of a corrected trajectory, `T_map_vehicle`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StampedPoseJson {
    stamp_s: f64,
    xyz: [f64; 3],
    wxyz: [f64; 4],
}

/// A new `T_map_odom` from `from_s` on (absent: the whole run).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdomAlignmentJson {
    #[serde(default)]
    from_s: Option<f64>,
    #[serde(default)]
    xyz: [f64; 3],
    #[serde(default = "identity_quaternion")]
    wxyz: [f64; 4],
}

fn wire_transform([x, y, z]: [f64; 3], [qw, qx, qy, qz]: [f64; 4]) -> v1::Transform {
    v1::Transform {
        x,
        y,
        z,
        qw,
        qx,
        qy,
        qz,
    }
}

impl CorrectionJson {
    /// The correction as the wire carries it (checked as every transport's is).
    pub fn to_wire(&self) -> Result<v1::NavigationCorrection, seamap_core::error::FieldError> {
        use v1::navigation_correction::Correction;
        let correction = match (&self.trajectory, &self.alignment) {
            (Some(poses), None) => Correction::Trajectory(v1::CorrectedTrajectory {
                poses: poses
                    .iter()
                    .map(|p| v1::StampedTransform {
                        stamp_s: p.stamp_s,
                        pose: Some(wire_transform(p.xyz, p.wxyz)),
                    })
                    .collect(),
            }),
            (None, Some(a)) => Correction::Alignment(v1::OdomAlignment {
                from_s: a.from_s,
                t_map_odom: Some(wire_transform(a.xyz, a.wxyz)),
            }),
            _ => {
                return Err(seamap_core::error::FieldError::new(
                    "navigation correction",
                    "correction",
                    "must set exactly one of trajectory and alignment",
                ));
            }
        };
        Ok(v1::NavigationCorrection {
            vehicle_id: self.vehicle_id.clone(),
            correction: Some(correction),
        })
    }
}

fn identity_quaternion() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// `POST /v1/sessions/{id}/occupancy`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OccupancyQuery {
    /// Query points.
    pub points: Vec<[f64; 3]>,
}

/// `POST /v1/sessions/{id}/check_path`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathCheckQuery {
    /// The polyline, map frame, metres.
    pub waypoints: Vec<[f64; 3]>,
    /// The safety radius, metres.
    pub radius_m: f64,
    /// What counts as an obstacle.
    #[serde(default)]
    pub obstacles: ObstaclesJson,
}

/// `POST /v1/sessions/{id}/clearance`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClearanceQuery {
    /// Query points.
    pub points: Vec<[f64; 3]>,
    /// What counts as an obstacle.
    #[serde(default)]
    pub obstacles: ObstaclesJson,
}

/// `"occupied"` (the default) or `"occupied_or_unknown"`.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstaclesJson {
    /// Occupied voxels.
    #[default]
    Occupied,
    /// Every voxel not known free.
    OccupiedOrUnknown,
}

impl From<ObstaclesJson> for Obstacles {
    fn from(o: ObstaclesJson) -> Self {
        match o {
            ObstaclesJson::Occupied => Obstacles::Occupied,
            ObstaclesJson::OccupiedOrUnknown => Obstacles::OccupiedOrUnknown,
        }
    }
}

/// `POST /v1/sessions/{id}/clear_box`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClearBox {
    /// Smallest corner.
    pub min: [f64; 3],
    /// Largest corner.
    pub max: [f64; 3],
}

/// `POST /v1/sessions/{id}/box`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxQueryJson {
    /// Smallest corner.
    pub min: [f64; 3],
    /// Largest corner.
    pub max: [f64; 3],
    /// States to return (default `["occupied"]`).
    #[serde(default)]
    pub states: Vec<String>,
}

impl BoxQueryJson {
    /// The state filter; an unknown name is an error.
    pub fn filter(&self) -> Result<StateFilter, seamap_core::error::FieldError> {
        if self.states.is_empty() {
            return Ok(StateFilter::OCCUPIED);
        }
        let mut f = StateFilter {
            occupied: false,
            free: false,
            unknown: false,
        };
        for s in &self.states {
            match s.as_str() {
                "occupied" => f.occupied = true,
                "free" => f.free = true,
                "unknown" => f.unknown = true,
                other => {
                    return Err(seamap_core::error::FieldError::new(
                        "box query",
                        "states",
                        format_args!("{other:?} is not \"occupied\", \"free\" or \"unknown\""),
                    ));
                }
            }
        }
        Ok(f)
    }
}

/// `POST /v1/sessions/{id}/ray`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RayQueryJson {
    /// Start, metres.
    pub origin: [f64; 3],
    /// Direction (need not be unit).
    pub direction: [f64; 3],
    /// Length, metres.
    pub max_range_m: f64,
}

/// A point of an `[x, y, z]` array.
pub fn point(xyz: [f64; 3]) -> Point {
    Point::new(xyz[0], xyz[1], xyz[2])
}

fn xyz(p: &Point) -> Value {
    json!([p.x, p.y, p.z])
}

/// A state's name.
pub fn state_name(state: VoxelState) -> &'static str {
    match state {
        VoxelState::Occupied => "occupied",
        VoxelState::Free => "free",
        VoxelState::Unknown => "unknown",
    }
}

/// An estimate (variance `null` for log-odds maps).
pub fn estimate(e: &VoxelEstimate) -> Value {
    json!({ "probability": e.probability, "variance": e.variance, "state": state_name(e.state), "observed": e.observed })
}

/// A voxel: its centre and estimate.
pub fn voxel(centre: &Point, e: &VoxelEstimate) -> Value {
    let mut v = estimate(e);
    v["centre"] = xyz(centre);
    v
}

/// A ray query's answer.
pub fn ray(q: &RayQuery, version: u64) -> Value {
    json!({
        "map_version": version,
        "hit": q.hit.as_ref().map(|h| json!({
            "centre": xyz(&h.centre), "distance_m": h.distance, "probability": h.estimate.probability,
        })),
        "unknown_before": q.unknown_before.len(),
        "crossed": q.crossed,
    })
}

/// A map delta, its voxels in columns as gRPC's `VoxelColumns` (`xyz_m` three values a
/// voxel; a log-odds map's variance `null`).
pub fn delta(d: &MapDelta) -> Value {
    let column =
        |f: &dyn Fn(&VoxelEstimate) -> Value| -> Vec<Value> { d.voxels.iter().map(|(_, e)| f(e)).collect() };
    json!({
        "map_version": d.version,
        "reset": d.reset,
        "resolution_m": d.resolution,
        "voxels": {
            "xyz_m": d.voxels.iter().flat_map(|(c, _)| [c.x, c.y, c.z]).collect::<Vec<f64>>(),
            "probability": column(&|e| json!(e.probability)),
            "variance": column(&|e| json!(e.variance)),
            "state": column(&|e| json!(state_name(e.state))),
            "observed": column(&|e| json!(e.observed)),
        },
    })
}

/// A vehicle's rig, as the viewer draws it, and where it has been (`GET
/// …/vehicles/{vehicle}/path`).
pub fn vehicle_path(vehicle: &str, rig: &VehicleRig, path: &VehiclePath) -> Value {
    let sonar = |mount: &SonarMount| {
        json!({
            "t_vehicle_sonar": pose(mount.t_vehicle_sonar()),
            "horizontal_aperture_deg": mount.horizontal_aperture().to_degrees(),
            "vertical_aperture_deg": mount.vertical_aperture().to_degrees(),
            "min_range_m": mount.min_range(),
            "max_range_m": mount.max_range(),
        })
    };
    let camera = rig.camera.as_ref().map(|c| {
        let (w, h) = (f64::from(c.model().width()), f64::from(c.model().height()));
        let corners: Vec<Value> = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)]
            .iter()
            .filter_map(|&(u, v)| c.model().unproject(nalgebra::Vector2::new(u, v)))
            .map(|ray| json!([ray.x, ray.y, ray.z]))
            .collect();
        json!({ "t_vehicle_camera": pose(c.t_vehicle_camera()), "corner_rays": corners })
    });
    json!({
        "vehicle_id": vehicle,
        "rig": { "name": rig.name, "horizontal": sonar(&rig.horizontal), "vertical": sonar(&rig.vertical), "camera": camera },
        "pose": path.latest.map(|(stamp, t)| { let mut p = pose(&t); p["stamp_s"] = json!(stamp); p }),
        "keyframes": {
            "stamp_s": path.keyframes.iter().map(|(t, _)| *t).collect::<Vec<f64>>(),
            "xyz_m": path.keyframes.iter().flat_map(|(_, t)| t.translation.vector.iter().copied().collect::<Vec<f64>>()).collect::<Vec<f64>>(),
            "every": path.spacing.max(1),
        },
    })
}

/// Map statistics.
pub fn statistics(s: &MapStats, resolution: f64) -> Value {
    json!({
        "map_version": s.version,
        "known": s.known,
        "occupied": s.occupied,
        "free": s.free,
        "uncertain": s.uncertain,
        "bounds": s.bounds.map(|(lo, hi)| json!({ "min": xyz(&lo), "max": xyz(&hi) })),
        "memory_bytes": s.memory_bytes,
        "resolution_m": resolution,
    })
}

/// A transform as `{"xyz", "wxyz"}`.
fn pose(t: &Transform) -> Value {
    let q = t.rotation.quaternion();
    json!({ "xyz": [t.translation.x, t.translation.y, t.translation.z], "wxyz": [q.w, q.i, q.j, q.k] })
}

fn vehicle(v: &VehicleSummary) -> Value {
    json!({
        "vehicle_id": v.id,
        "rig_name": v.rig_name,
        "alignment": pose(&v.alignment),
        "received": v.received,
        "rejected": v.rejected,
        "frame_sets": v.frame_sets,
        "keyframes": v.keyframes,
        "sonar_only_keyframes": v.sonar_only_keyframes,
        "point_clouds": v.point_clouds,
        "queue_depth": v.queue_depth,
        "streams": v
            .streams
            .iter()
            .map(|(id, held)| json!({ "stream_id": id, "held_through": held }))
            .collect::<Vec<_>>(),
        "held": {
            "pose_s": v.held[0],
            "horizontal_ping_s": v.held[1],
            "vertical_ping_s": v.held[2],
            "camera_frame_s": v.held[3],
            "point_cloud_s": v.held[4],
        },
    })
}

/// A session.
pub fn session(s: &SessionSummary) -> Value {
    json!({
        "session_id": s.id,
        "name": s.spec.name,
        "preset": s.spec.preset,
        "method": s.spec.method.slug(),
        "segmentation": s.spec.segmentation.to_string(),
        "segmentation_classes": s.spec.classes,
        "retain_raw": s.spec.retain_raw,
        "state": if s.closed { "closed" } else { "open" },
        "created_s": s.created.duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64()),
        "vehicles": s.vehicles.iter().map(vehicle).collect::<Vec<_>>(),
        "statistics": statistics(&s.map, s.resolution),
    })
}

/// A 2-D occupancy grid in `nav_msgs/OccupancyGrid`'s layout: `info` (cell edge, width,
/// height, the lower-left corner's pose) and `data` row-major from the lower-left.
pub(super) fn occupancy_grid(grid: &OccupancyGrid, version: u64) -> Value {
    json!({
        "map_version": version,
        "z_range_m": grid.z_range,
        "info": {
            "resolution": grid.resolution,
            "width": grid.width,
            "height": grid.height,
            "origin": {
                "position": { "x": grid.origin[0], "y": grid.origin[1], "z": 0.0 },
                "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 },
            },
        },
        "data": grid.data,
    })
}

/// A point's clearance: its voxel, the distance to the nearest occupied voxel's centre
/// (null beyond the maximum distance), that voxel, and the unit direction away from it.
pub(super) fn clearance(c: &PointClearance) -> Value {
    json!({
        "key": [c.key.x, c.key.y, c.key.z],
        "distance_m": c.distance,
        "obstacle": c.obstacle.map(|(k, centre)| json!({ "key": [k.x, k.y, k.z], "centre": xyz(&centre) })),
        "gradient": c.gradient.map(|g| json!([g.x, g.y, g.z])),
    })
}

/// A path check.
pub(super) fn path_check(c: &PathCheck, version: u64) -> Value {
    json!({
        "map_version": version,
        "length_m": c.length,
        "blocked": c.blocked.map(|b| json!({
            "along_m": b.along,
            "point": xyz(&b.point),
            "obstacle": { "key": [b.obstacle.0.x, b.obstacle.0.y, b.obstacle.0.z], "centre": xyz(&b.obstacle.1) },
        })),
        "tube_voxels": c.tube_voxels,
        "unknown_voxels": c.unknown_voxels,
        "unknown_fraction": c.unknown_fraction(),
        "least_clearance": c.least_clearance.map(|l| json!({
            "distance_m": l.distance, "along_m": l.along, "point": xyz(&l.point),
        })),
    })
}
