//! A session's map as Foxglove messages, encoded once per map version and shared by every
//! connection that publishes it (a scene of many voxels is megabytes of JSON).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use seamap_core::formats::foxglove_messages::{FoxgloveSchema, point_cloud, scene_update};

use crate::api::foxglove::channels::map_frame;
use crate::session::{MappingSession, SessionRegistry};

/// An encoded message of a map version.
#[derive(Debug, Clone)]
pub(super) struct Encoded {
    pub(super) version: u64,
    pub(super) payload: Arc<Vec<u8>>,
    /// What encoding it took.
    pub(super) cost: Duration,
}

type Slot = Arc<tokio::sync::Mutex<Option<Encoded>>>;

/// The newest encoded scene and cloud of each session.
#[derive(Debug, Default)]
pub(super) struct MapMessages(Mutex<HashMap<(Arc<str>, FoxgloveSchema), Slot>>);

impl MapMessages {
    /// The session's map now as `schema` (a `SceneUpdate` or a `PointCloud`) stamped
    /// `stamp`, encoded unless it already was at this version.
    pub(super) async fn get(&self, session: &MappingSession, schema: FoxgloveSchema, stamp: f64) -> Encoded {
        let slot = {
            let mut slots = self.0.lock().expect("map messages lock");
            Arc::clone(slots.entry((session.id().into(), schema)).or_default())
        };
        // One encoding per session and schema at a time; the others wait for it.
        let mut slot = slot.lock().await;
        if let Some(encoded) = slot.as_ref()
            && encoded.version == session.map_version()
        {
            return encoded.clone();
        }
        let started = Instant::now();
        let occupied = session.occupied_voxels().await;
        let frame = map_frame(session.id());
        let payload = tokio::task::spawn_blocking(move || {
            let message = match schema {
                FoxgloveSchema::SceneUpdate => scene_update(&occupied.value, stamp, &frame),
                _ => point_cloud(&occupied.value, stamp, &frame),
            };
            message.to_string().into_bytes()
        })
        .await
        .expect("encoding a map message");
        let encoded = Encoded {
            version: occupied.version,
            payload: Arc::new(payload),
            cost: started.elapsed(),
        };
        *slot = Some(encoded.clone());
        encoded
    }

    /// Forgets the sessions that are gone.
    pub(super) fn retain_open(&self, registry: &SessionRegistry) {
        let mut slots = self.0.lock().expect("map messages lock");
        slots.retain(|(session, _), _| registry.get(session).is_ok());
    }
}
