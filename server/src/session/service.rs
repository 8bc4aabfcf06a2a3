//! What every session of a service shares: its settings, its counters and the fusion
//! pool.

use std::sync::Arc;

use tokio::sync::Semaphore;

use crate::session::{ResourceLimits, ServiceMetrics};
use seamap_segmentation::OnnxSettings;

/// Queue lengths, the fusion pool every session of a service shares, how ONNX
/// segmentation models are run, and how far clearance is kept.
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceSettings {
    /// Items a vehicle's queue holds before its senders wait.
    pub vehicle_queue: usize,
    /// Keyframes a session's map writer holds before the vehicle workers wait.
    pub map_queue: usize,
    /// Frame batches fused at once, across sessions.
    pub fusion_workers: usize,
    /// Sessions at most.
    pub max_sessions: usize,
    /// Vehicles per session at most.
    pub max_vehicles: usize,
    /// What one client can make a session hold.
    pub limits: ResourceLimits,
    /// The ONNX Runtime and the segmentation pools of sessions that run a model.
    pub onnx: OnnxSettings,
    /// How far each session's clearance field holds distances, metres (at most 126
    /// voxels of its map).
    pub clearance_max_distance_m: f64,
}

impl Default for ServiceSettings {
    fn default() -> Self {
        Self {
            vehicle_queue: 64,
            map_queue: 16,
            fusion_workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            max_sessions: 64,
            max_vehicles: 16,
            limits: ResourceLimits::default(),
            onnx: OnnxSettings::default(),
            clearance_max_distance_m: 2.0,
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
    /// `settings.fusion_workers` (at least one), counters at zero.
    pub(crate) fn new(settings: ServiceSettings) -> Self {
        Self {
            pool: Arc::new(Semaphore::new(settings.fusion_workers.max(1))),
            settings,
            metrics: Arc::default(),
        }
    }
}
