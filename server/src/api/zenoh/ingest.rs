//! Zenoh ingest: samples under `seamap/<session>/<vehicle>/…` into their sessions.

use std::sync::Arc;

use prost::Message;
use seamap_proto::v1;
use v1::sensor_message::Payload;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

use crate::api::ingest_stream::decode_off_runtime;
use crate::api::zenoh::keys;
use crate::api::zenoh::keys::IngestKind;
use crate::session::{ItemOrigin, SessionRegistry};
use seamap_core::session::{Refusal, RefusalReason};
use seamap_proto::convert::{logged_item_bytes, refusal_reason_to_wire};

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
    let malformed = |message: String| {
        session.count_refused_at_edge(vehicle_id);
        edge(RefusalReason::Malformed, message)
    };
    let payload = payload.map_err(undecodable).map_err(malformed)?;
    if let Payload::CameraFrame(frame) = &payload {
        let sizes = [
            frame.image.as_ref().map(|i| (i.width, i.height)),
            frame.mask.as_ref().map(|m| (m.width, m.height)),
        ];
        session.check_frame_size(vehicle_id, sizes).map_err(|refusal| {
            session.count_refused_at_edge(vehicle_id);
            edge(refusal.reason, refusal.message)
        })?;
    }
    let message = v1::SensorMessage {
        vehicle_id: vehicle_id.to_owned(),
        payload: Some(payload),
    };
    let logged = session.is_durable().then(|| logged_item_bytes("", 0, &message));
    let data = decode_off_runtime(message)
        .await
        .map_err(|e| malformed(e.to_string()))?;
    let origin = ItemOrigin {
        record: logged,
        ..ItemOrigin::default()
    };
    session.submit(vehicle_id, data, origin, None).await.map(|_| ())
}
