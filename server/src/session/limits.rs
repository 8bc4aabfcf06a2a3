//! The bounds on what one client can make a session (or the service) hold: each has a
//! setting, a counter of the times it refused or dropped something, and a refusal that
//! names it (docs/security.md lists them with their defaults).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use seamap_core::vehicle::SyncLimits;

/// The service's resource bounds (the `[limits]` settings; sessions and vehicles per
/// session are in `[ingest]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResourceLimits {
    /// Pixels of a rig's camera at most: its ray table costs 8 bytes a pixel, built once
    /// per vehicle.
    pub max_camera_pixels: usize,
    /// Messages each synchroniser stream of a vehicle buffers at most.
    pub sync_max_items: usize,
    /// Bytes a vehicle's synchroniser buffers at most, all streams together.
    pub sync_max_bytes: usize,
    /// Watchers of the whole service at most.
    pub max_watchers: usize,
    /// Watchers of one session at most.
    pub max_watchers_per_session: usize,
    /// Bytes of deltas a watcher may leave unread before its watch is ended.
    pub watch_backlog_bytes: usize,
    /// Bytes of voxel storage a session's map may reach; past it inserts stop and ingest
    /// is refused, queries go on.
    pub max_map_bytes: usize,
}

impl Default for ResourceLimits {
    fn default() -> Self {
        let sync = SyncLimits::default();
        Self {
            max_camera_pixels: 3840 * 2160,
            sync_max_items: sync.max_items,
            sync_max_bytes: sync.max_bytes,
            max_watchers: 256,
            max_watchers_per_session: 32,
            watch_backlog_bytes: 8 << 20,
            max_map_bytes: 2 << 30,
        }
    }
}

impl ResourceLimits {
    /// Refuses a bound of 0, naming it: each must let something through.
    pub fn validate(&self) -> Result<(), seamap_core::FieldError> {
        for (field, value) in [
            ("max_camera_pixels", self.max_camera_pixels),
            ("sync_max_items", self.sync_max_items),
            ("sync_max_bytes", self.sync_max_bytes),
            ("max_watchers", self.max_watchers),
            ("max_watchers_per_session", self.max_watchers_per_session),
            ("watch_backlog_bytes", self.watch_backlog_bytes),
            ("max_map_bytes", self.max_map_bytes),
        ] {
            seamap_core::error::at_least_one("setting", field, value)?;
        }
        Ok(())
    }

    /// The synchroniser's part.
    pub fn sync(&self) -> SyncLimits {
        SyncLimits {
            max_items: self.sync_max_items,
            max_bytes: self.sync_max_bytes,
        }
    }
}

/// One bound, for refusals and the `seamap_limit_reached_total` counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Limit {
    /// `ingest.max_sessions`.
    Sessions,
    /// `ingest.max_vehicles`.
    VehiclesPerSession,
    /// `ingest.max_item_bytes`.
    ItemBytes,
    /// `limits.max_camera_pixels`.
    CameraPixels,
    /// `limits.sync_max_items` or `limits.sync_max_bytes` (messages dropped).
    SyncBuffer,
    /// `limits.max_watchers`.
    Watchers,
    /// `limits.max_watchers_per_session`.
    WatchersPerSession,
    /// `limits.watch_backlog_bytes`.
    WatchBacklog,
    /// `limits.max_map_bytes`.
    MapBytes,
}

impl Limit {
    /// All of them, in a fixed order.
    pub const ALL: [Limit; 9] = [
        Limit::Sessions,
        Limit::VehiclesPerSession,
        Limit::ItemBytes,
        Limit::CameraPixels,
        Limit::SyncBuffer,
        Limit::Watchers,
        Limit::WatchersPerSession,
        Limit::WatchBacklog,
        Limit::MapBytes,
    ];

    /// The setting that raises it.
    pub fn setting(self) -> &'static str {
        match self {
            Limit::Sessions => "ingest.max_sessions",
            Limit::VehiclesPerSession => "ingest.max_vehicles",
            Limit::ItemBytes => "ingest.max_item_bytes",
            Limit::CameraPixels => "limits.max_camera_pixels",
            Limit::SyncBuffer => "limits.sync_max_items / limits.sync_max_bytes",
            Limit::Watchers => "limits.max_watchers",
            Limit::WatchersPerSession => "limits.max_watchers_per_session",
            Limit::WatchBacklog => "limits.watch_backlog_bytes",
            Limit::MapBytes => "limits.max_map_bytes",
        }
    }

    /// Its metrics label, e.g. `camera_pixels`.
    pub fn label(self) -> &'static str {
        match self {
            Limit::Sessions => "sessions",
            Limit::VehiclesPerSession => "vehicles_per_session",
            Limit::ItemBytes => "item_bytes",
            Limit::CameraPixels => "camera_pixels",
            Limit::SyncBuffer => "sync_buffer",
            Limit::Watchers => "watchers",
            Limit::WatchersPerSession => "watchers_per_session",
            Limit::WatchBacklog => "watch_backlog",
            Limit::MapBytes => "map_bytes",
        }
    }

    fn index(self) -> usize {
        Self::ALL
            .iter()
            .position(|l| *l == self)
            .expect("ALL lists every limit")
    }
}

/// Something refused because a bound was reached: what, and the bound's value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: the limit {} is {value}", .limit.setting())]
pub struct LimitReached {
    /// The bound.
    pub limit: Limit,
    /// Its value.
    pub value: u64,
    /// What was refused, and how much it asked for.
    pub what: String,
}

impl LimitReached {
    /// A refusal by `limit` of value `value`.
    pub fn new(limit: Limit, value: usize, what: impl std::fmt::Display) -> Self {
        Self {
            limit,
            value: value as u64,
            what: what.to_string(),
        }
    }
}

/// Times each bound refused or dropped something.
#[derive(Debug, Default)]
pub struct LimitCounters([AtomicU64; Limit::ALL.len()]);

impl LimitCounters {
    /// Counts `n` more for `limit`.
    pub fn count(&self, limit: Limit, n: u64) {
        self.0[limit.index()].fetch_add(n, Ordering::Relaxed);
    }

    /// The counts, per limit of [`Limit::ALL`].
    pub fn read(&self) -> [u64; Limit::ALL.len()] {
        std::array::from_fn(|i| self.0[i].load(Ordering::Relaxed))
    }
}

/// A watcher's place in its session's and the service's counts; given back when dropped.
#[derive(Debug)]
pub(crate) struct WatcherSlot {
    session: Arc<AtomicUsize>,
    service: Arc<AtomicUsize>,
}

impl WatcherSlot {
    /// Takes a place, or names the bound that is full.
    pub(crate) fn take(
        session: &Arc<AtomicUsize>,
        service: &Arc<AtomicUsize>,
        limits: &ResourceLimits,
        session_id: &str,
    ) -> Result<Self, LimitReached> {
        let slot = Self {
            session: Arc::clone(session),
            service: Arc::clone(service),
        };
        // Counted first, so that two watchers racing for the last place cannot both win.
        let in_session = session.fetch_add(1, Ordering::AcqRel) + 1;
        let in_service = service.fetch_add(1, Ordering::AcqRel) + 1;
        if in_service > limits.max_watchers {
            return Err(LimitReached::new(
                Limit::Watchers,
                limits.max_watchers,
                format_args!("{} watchers are open on this server", in_service - 1),
            ));
        }
        if in_session > limits.max_watchers_per_session {
            return Err(LimitReached::new(
                Limit::WatchersPerSession,
                limits.max_watchers_per_session,
                format_args!("session {session_id:?} has {} watchers", in_session - 1),
            ));
        }
        Ok(slot)
    }
}

impl Drop for WatcherSlot {
    fn drop(&mut self) {
        self.session.fetch_sub(1, Ordering::AcqRel);
        self.service.fetch_sub(1, Ordering::AcqRel);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_read_from_the_file_keys_and_a_zero_bound_is_refused_by_name() {
        let limits: ResourceLimits = toml::from_str("max_watchers = 3").unwrap();
        assert_eq!(limits.max_watchers, 3);
        assert_eq!(limits.max_map_bytes, ResourceLimits::default().max_map_bytes);
        assert!(toml::from_str::<ResourceLimits>("max_watcher = 3").is_err());
        let error = ResourceLimits {
            sync_max_bytes: 0,
            ..ResourceLimits::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(error.field, "sync_max_bytes");
        ResourceLimits::default().validate().unwrap();
    }
}
