//! The one way an item enters a session, whatever transport brought it (gRPC, Zenoh,
//! ROS 2, and any later one): its size against `ingest.max_item_bytes`, a camera frame's
//! stated sizes against the rig before anything is decoded, its log record kept as it
//! came on the wire, decoding off the async threads, then the session's own checks
//! (`session/admission.rs`). Every refusal is counted once: those made here by the
//! session's [`MappingSession::refused_at_edge`], the session's by itself.

use prost::Message;
use seamap_proto::v1;

use crate::session::{FrameSizes, ItemOrigin, ItemTicket, MappingSession, Submitted};
use seamap_core::error::FieldError;
use seamap_core::sensors::SensorData;
use seamap_core::session_data::{Refusal, RefusalReason};
use seamap_proto::convert::{logged_item_bytes, sensor_data_from_wire};

/// Items at least this large (encoded) are decoded on a blocking thread: a compressed
/// camera image or a large ping takes milliseconds, which the async workers must not.
const DECODE_OFF_RUNTIME_BYTES: usize = 64 << 10;

/// An item as a transport received it.
pub(crate) enum Incoming {
    /// A wire message (gRPC's, decoded with the stream's frame).
    Message(v1::SensorMessage),
    /// Bytes that decode into one, once their size is checked (a Zenoh payload), or say
    /// why they do not.
    Encoded(Box<dyn FnOnce() -> Result<v1::SensorMessage, String> + Send>),
    /// An item the transport decoded itself (ROS 2's CDR, once [`check_size`] let it),
    /// or why it could not.
    Decoded(Result<SensorData, String>),
}

impl std::fmt::Debug for Incoming {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Incoming::Message(m) => f.debug_tuple("Message").field(m).finish(),
            Incoming::Encoded(_) => f.write_str("Encoded(..)"),
            Incoming::Decoded(d) => f.debug_tuple("Decoded").field(d).finish(),
        }
    }
}

/// Where an item came from and how large it was.
#[derive(Debug, Clone, Default)]
pub(crate) struct Arrival {
    /// The sender's stream id (empty: none) and its sequence number there.
    pub(crate) stream_id: String,
    pub(crate) sequence: u64,
    /// Bytes as received.
    pub(crate) size: usize,
}

/// Hands one item of `vehicle_id`'s to `session`: see the module's description. Waits
/// while the vehicle's queue is full.
pub(crate) async fn admit(
    session: &MappingSession,
    vehicle_id: &str,
    item: Incoming,
    arrival: Arrival,
    max_item_bytes: usize,
    ticket: Option<ItemTicket>,
) -> Result<Submitted, Refusal> {
    let Arrival {
        stream_id,
        sequence,
        size,
    } = arrival;
    let checked = async {
        check_size(session, vehicle_id, size, max_item_bytes)?;
        let malformed = |reason: String| {
            session.refused_at_edge(vehicle_id, Refusal::new(RefusalReason::Malformed, reason))
        };
        match item {
            Incoming::Decoded(decoded) => Ok((decoded.map_err(malformed)?, None)),
            Incoming::Message(message) => wire_item(session, vehicle_id, message, &stream_id, sequence).await,
            Incoming::Encoded(decode) => {
                let message = decode().map_err(malformed)?;
                wire_item(session, vehicle_id, message, &stream_id, sequence).await
            }
        }
    };
    let (data, record) = match checked.await {
        Ok(checked) => checked,
        Err(refusal) => {
            if let Some(ticket) = ticket {
                ticket.dismiss(); // answered here
            }
            return Err(refusal);
        }
    };
    let origin = ItemOrigin {
        stream_id,
        sequence,
        record,
    };
    session.submit(vehicle_id, data, origin, ticket).await
}

/// Refuses (and counts) an item of `size` bytes over `ingest.max_item_bytes`. [`admit`]
/// checks it first; a transport that decodes items itself (ROS 2) checks it before it
/// decodes.
pub(crate) fn check_size(
    session: &MappingSession,
    vehicle_id: &str,
    size: usize,
    max_item_bytes: usize,
) -> Result<(), Refusal> {
    if size <= max_item_bytes {
        return Ok(());
    }
    Err(session.refused_at_edge(
        vehicle_id,
        Refusal::new(
            RefusalReason::TooLarge,
            format_args!(
                "the message is {size} bytes, more than the server's limit of {max_item_bytes} (max_item_bytes)"
            ),
        ),
    ))
}

/// A wire message's item and (on a durable session) its log record: a camera frame's
/// stated sizes are checked first, then it is decoded.
async fn wire_item(
    session: &MappingSession,
    vehicle_id: &str,
    message: v1::SensorMessage,
    stream_id: &str,
    sequence: u64,
) -> Result<(SensorData, Option<Vec<u8>>), Refusal> {
    if let Some(v1::sensor_message::Payload::CameraFrame(frame)) = &message.payload {
        let sizes = FrameSizes {
            image: frame.image.as_ref().map(|i| (i.width, i.height)),
            mask: frame.mask.as_ref().map(|m| (m.width, m.height)),
        };
        session
            .check_stated_frame(vehicle_id, sizes)
            .map_err(|refusal| session.refused_at_edge(vehicle_id, refusal))?;
    }
    let record = session
        .is_durable()
        .then(|| logged_item_bytes(stream_id, sequence, &message));
    let data = decode_off_runtime(message)
        .await
        .map_err(|e| session.refused_at_edge(vehicle_id, Refusal::new(RefusalReason::Malformed, e)))?;
    Ok((data, record))
}

/// A wire message's domain item, decoded where it does not hold up the async workers.
async fn decode_off_runtime(message: v1::SensorMessage) -> Result<SensorData, FieldError> {
    if message.encoded_len() < DECODE_OFF_RUNTIME_BYTES {
        return sensor_data_from_wire(message);
    }
    tokio::task::spawn_blocking(move || sensor_data_from_wire(message))
        .await
        .expect("decoding does not panic")
}
