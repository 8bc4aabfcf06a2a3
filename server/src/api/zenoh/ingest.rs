//! Zenoh ingest: samples under `seamap/<session>/<vehicle>/…` into their sessions.

use std::sync::Arc;

use prost::Message;
use seamap_proto::v1;
use v1::sensor_message::Payload;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

use crate::api::zenoh::keys;
use crate::api::zenoh::keys::IngestKind;
use crate::session::{ItemOrigin, SessionRegistry};
use seamap_core::session::{Refusal, RefusalReason};
use seamap_proto::convert::{logged_item_bytes, refusal_reason_to_wire, sensor_data_from_wire};

/// Samples a subscriber holds before Zenoh's own flow control takes over.
pub(super) const SUBSCRIBER_DEPTH: usize = 64;

/// Takes samples until the subscriber closes; each waits for room in its vehicle's queue.
pub(super) async fn run(
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    zenoh: zenoh::Session,
    registry: Arc<SessionRegistry>,
    max_item_bytes: usize,
) {
    while let Ok(sample) = subscriber.recv_async().await {
        let key = sample.key_expr().as_str().to_owned();
        let Some((session_id, vehicle_id, kind)) = keys::parse_ingest(&key) else {
            if !keys::is_concrete(&key) {
                tracing::debug!(key, "Zenoh put on a key with wildcards ignored");
            }
            continue;
        };
        if let Err(refusal) = take(&registry, session_id, vehicle_id, kind, &sample, max_item_bytes).await {
            tracing::debug!(key, %refusal, "Zenoh ingest item refused");
            let rejection = v1::Rejection {
                sequence: 0,
                vehicle_id: vehicle_id.to_owned(),
                reason: refusal_reason_to_wire(refusal.reason) as i32,
                message: refusal.message,
            };
            let report = zenoh
                .put(
                    keys::rejections(session_id, vehicle_id),
                    rejection.encode_to_vec(),
                )
                .congestion_control(CongestionControl::Drop)
                .await;
            if let Err(error) = report {
                tracing::debug!(%error, "could not publish a rejection");
            }
        }
    }
}

async fn take(
    registry: &SessionRegistry,
    session_id: &str,
    vehicle_id: &str,
    kind: IngestKind,
    sample: &Sample,
    max_item_bytes: usize,
) -> Result<(), Refusal> {
    let edge = |reason, message: String| {
        registry.metrics().count_refused(reason);
        Refusal::new(reason, message)
    };
    let session = registry
        .get(session_id)
        .map_err(|e| edge(RefusalReason::UnknownSession, e.to_string()))?;
    let bytes = sample.payload().to_bytes();
    if bytes.len() > max_item_bytes {
        session.count_refused_at_edge(vehicle_id);
        return Err(edge(
            RefusalReason::TooLarge,
            format!(
                "the payload is {} bytes, more than the server's limit of {max_item_bytes} (max_item_bytes)",
                bytes.len()
            ),
        ));
    }
    let undecodable = |e: prost::DecodeError| format!("the payload is not a {kind:?} message: {e}");
    let payload = match kind {
        IngestKind::Sonar => v1::SonarPing::decode(bytes.as_ref()).map(Payload::SonarPing),
        IngestKind::Camera => v1::CameraFrame::decode(bytes.as_ref()).map(Payload::CameraFrame),
        IngestKind::Pose => v1::Pose::decode(bytes.as_ref()).map(Payload::Pose),
    };
    let mut logged = None;
    let decoded = payload.map_err(undecodable).and_then(|payload| {
        let message = v1::SensorMessage {
            vehicle_id: vehicle_id.to_owned(),
            payload: Some(payload),
        };
        if session.is_durable() {
            logged = Some(logged_item_bytes("", 0, &message));
        }
        sensor_data_from_wire(message).map_err(|e| e.to_string())
    });
    let data = decoded.map_err(|message| {
        session.count_refused_at_edge(vehicle_id);
        edge(RefusalReason::Malformed, message)
    })?;
    let origin = ItemOrigin {
        record: logged,
        ..ItemOrigin::default()
    };
    session.submit(vehicle_id, data, origin, None).await.map(|_| ())
}
