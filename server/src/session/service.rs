//! What every session of a service shares: its settings, its counters and the fusion
//! pool.

use std::sync::Arc;

use tokio::sync::Semaphore;

use seamap_core::FieldError;
use seamap_core::correction::MoveTolerance;
use seamap_core::error::at_least_one;
use seamap_segmentation::OnnxSettings;
use serde::{Deserialize, Serialize};

use crate::session::{ResourceLimits, ServiceMetrics};

/// What a service is run with: its queues and bounds, how ONNX segmentation models are
/// run, and what planners ask of its maps. Each part is a section of the server's
/// configuration file, with its defaults on its own type.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ServiceSettings {
    /// Queue lengths, the fusion pool, and how much a service takes in (`[ingest]`).
    pub ingest: IngestSettings,
    /// What one client can make a session hold (`[limits]`).
    pub limits: ResourceLimits,
    /// The ONNX Runtime and the segmentation pools of sessions that run a model
    /// (`[onnx]`).
    pub onnx: OnnxSettings,
    /// What planners ask of the maps (`[planner]`).
    pub planner: PlannerSettings,
    /// How maps follow corrected navigation (`[correction]`).
    pub correction: CorrectionSettings,
}

impl ServiceSettings {
    /// Refuses settings a service cannot run with, naming the key (`ingest.map_queue`).
    pub fn validate(&self) -> Result<(), FieldError> {
        self.ingest.validate().map_err(|e| e.within("ingest"))?;
        self.limits.validate().map_err(|e| e.within("limits"))?;
        self.onnx.validate().map_err(|e| e.within("onnx"))?;
        self.planner.validate().map_err(|e| e.within("planner"))?;
        self.correction.validate().map_err(|e| e.within("correction"))
    }
}

/// Queue lengths, the fusion pool every session of a service shares, and how much a
/// service takes in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IngestSettings {
    /// Items a vehicle's queue holds before its senders wait.
    pub vehicle_queue: usize,
    /// Keyframes a session's map writer holds before the vehicle workers wait.
    pub map_queue: usize,
    /// Frame batches fused at once, across sessions; 0 is one per core.
    pub fusion_workers: usize,
    /// Largest ingest item a transport accepts, bytes.
    pub max_item_bytes: usize,
    /// Sessions at most.
    pub max_sessions: usize,
    /// Vehicles per session at most.
    pub max_vehicles: usize,
}

impl Default for IngestSettings {
    fn default() -> Self {
        Self {
            vehicle_queue: 64,
            map_queue: 16,
            fusion_workers: 0,
            max_item_bytes: 16 << 20,
            max_sessions: 64,
            max_vehicles: 16,
        }
    }
}

impl IngestSettings {
    /// Refuses a queue or bound of 0, naming it.
    pub fn validate(&self) -> Result<(), FieldError> {
        for (field, value) in [
            ("vehicle_queue", self.vehicle_queue),
            ("map_queue", self.map_queue),
            ("max_item_bytes", self.max_item_bytes),
            ("max_sessions", self.max_sessions),
            ("max_vehicles", self.max_vehicles),
        ] {
            at_least_one("setting", field, value)?;
        }
        Ok(())
    }

    /// Frame batches fused at once: `fusion_workers`, or one per core where it is 0.
    pub fn fusion_pool(&self) -> usize {
        match self.fusion_workers {
            0 => std::thread::available_parallelism().map_or(2, |n| n.get()),
            n => n,
        }
    }
}

/// What planners ask of the maps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerSettings {
    /// How far each session's clearance field holds distances, metres (at most 126
    /// voxels of its map).
    pub max_distance_m: f64,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self { max_distance_m: 2.0 }
    }
}

impl PlannerSettings {
    /// Refuses a distance that is not a positive number of metres.
    pub fn validate(&self) -> Result<(), FieldError> {
        let d = self.max_distance_m;
        if d.is_finite() && d > 0.0 {
            Ok(())
        } else {
            Err(FieldError::new(
                "setting",
                "max_distance_m",
                format_args!("is {d}: it must be a positive number of metres"),
            ))
        }
    }
}

/// How maps follow corrected navigation (docs/corrections.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CorrectionSettings {
    /// A keyframe whose corrected pose is less than this far from where it is mapped
    /// stays there, metres.
    pub move_tolerance_m: f64,
    /// … and turned less than this, degrees.
    pub move_tolerance_deg: f64,
    /// Bytes of keyframe points a session keeps for re-integration (16 per point); past
    /// it the oldest keyframes are frozen where they are mapped, and a correction that
    /// would move one is refused.
    pub max_keyframe_bytes: usize,
}

impl Default for CorrectionSettings {
    fn default() -> Self {
        let tolerance = MoveTolerance::default();
        Self {
            move_tolerance_m: tolerance.translation,
            move_tolerance_deg: tolerance.rotation.to_degrees(),
            max_keyframe_bytes: 1 << 30,
        }
    }
}

impl CorrectionSettings {
    /// Refuses a negative or non-finite tolerance, naming it.
    pub fn validate(&self) -> Result<(), FieldError> {
        seamap_core::error::non_negative("setting", "move_tolerance_m", self.move_tolerance_m)?;
        seamap_core::error::non_negative("setting", "move_tolerance_deg", self.move_tolerance_deg)?;
        Ok(())
    }

    /// The tolerance as the core takes it.
    pub fn tolerance(&self) -> MoveTolerance {
        MoveTolerance {
            translation: self.move_tolerance_m,
            rotation: self.move_tolerance_deg.to_radians(),
        }
    }
}

/// What the sessions of a service share.
#[derive(Debug)]
pub(crate) struct ServiceContext {
    pub(crate) settings: ServiceSettings,
    pub(crate) metrics: Arc<ServiceMetrics>,
    pub(crate) pool: Arc<Semaphore>,
}

impl ServiceContext {
    /// The context of a service with these settings: a fusion pool of
    /// `settings.ingest.fusion_pool()`, counters at zero.
    pub(crate) fn new(settings: ServiceSettings) -> Self {
        Self {
            pool: Arc::new(Semaphore::new(settings.ingest.fusion_pool())),
            settings,
            metrics: Arc::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_setting_is_named_with_its_section() {
        ServiceSettings::default().validate().unwrap();
        let mut settings = ServiceSettings::default();
        settings.ingest.map_queue = 0;
        assert_eq!(settings.validate().unwrap_err().field, "ingest.map_queue");
        let mut settings = ServiceSettings::default();
        settings.planner.max_distance_m = f64::NAN;
        assert_eq!(settings.validate().unwrap_err().field, "planner.max_distance_m");
        let mut settings = ServiceSettings::default();
        settings.onnx.workers = 0;
        assert_eq!(settings.validate().unwrap_err().field, "onnx.workers");
    }

    #[test]
    fn zero_fusion_workers_is_one_per_core() {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        assert_eq!(IngestSettings::default().fusion_pool(), cores);
        let three = IngestSettings {
            fusion_workers: 3,
            ..IngestSettings::default()
        };
        assert_eq!(three.fusion_pool(), 3);
    }
}
