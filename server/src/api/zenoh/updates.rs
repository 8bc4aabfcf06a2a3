//! Zenoh updates: every session's deltas on `seamap/<session>/map/updates`.

use std::sync::Arc;

use prost::Message;
use tokio::sync::broadcast::error::RecvError;
use zenoh::qos::CongestionControl;

use crate::api::zenoh::keys;
use crate::session::{MappingSession, SessionRegistry};
use seamap_proto::convert::delta_to_wire;

/// Publishes the deltas of every session, existing and created later.
pub(super) async fn run(zenoh: zenoh::Session, registry: Arc<SessionRegistry>) {
    let mut created = registry.subscribe_created();
    for session in registry.list() {
        tokio::spawn(publish(zenoh.clone(), session));
    }
    loop {
        match created.recv().await {
            Ok(session) => {
                tokio::spawn(publish(zenoh.clone(), session));
            }
            Err(RecvError::Lagged(_)) => {
                tracing::warn!(
                    "missed session creations; some sessions' updates are not published over Zenoh"
                );
            }
            Err(RecvError::Closed) => return,
        }
    }
}

/// Publishes one session's deltas from its current version until it is deleted.
async fn publish(zenoh: zenoh::Session, session: Arc<MappingSession>) {
    let key = keys::updates(session.id());
    let publisher = match zenoh
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .await
    {
        Ok(p) => p,
        Err(error) => {
            tracing::warn!(key, %error, "cannot publish updates");
            return;
        }
    };
    let mut watch = session.watch(session.map_version()).await;
    drop(session); // a deleted session's watch ends; do not keep it alive
    while let Some(delta) = watch.next().await {
        if let Err(error) = publisher.put(delta_to_wire(&delta, None).encode_to_vec()).await {
            tracing::warn!(key, %error, "could not publish an update");
        }
    }
}
