//! Every check an item passes before its session accepts it, in one place: the session
//! takes ingest (not closed, the server not stopping), its map has room, the vehicle is
//! registered, the item is not one the session holds already, its stream id fits, a
//! camera frame fits the rig; then it is logged (a durable session's) and queued into
//! its vehicle's pipeline. Each refusal is counted once, here.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use tokio::sync::mpsc;

use crate::session::durability::Durability;
use crate::session::limits::{Limit, LimitReached};
use crate::session::vehicle_table::VehicleTable;
use crate::session::vehicle_worker::VehicleJob;
use crate::session::{ItemTicket, MapGaugeValues, ServiceMetrics};
use crate::storage::LoggedItem;
use seamap_core::error::shown;
use seamap_core::sensors::{SensorData, VehicleRig};
use seamap_core::session_data::{Refusal, RefusalReason};

/// Distinct sender stream ids a vehicle keeps positions of (in memory and in every
/// snapshot) at most.
pub const MAX_STREAMS_PER_VEHICLE: usize = 256;

/// Where an ingest item came from: its sender's stream and number, and (for a durable
/// session, [`MappingSession::is_durable`](crate::session::MappingSession::is_durable))
/// the log record of the item as it came on the wire (`logged_item_bytes` of the stream
/// id, the sequence and the wire message).
#[derive(Debug, Clone, Default)]
pub struct ItemOrigin {
    /// The sender's stream id (empty: none; nothing is then recognised as a duplicate).
    pub stream_id: String,
    /// Its sequence number in that stream.
    pub sequence: u64,
    /// The item's log record; a durable session encodes one from the item if it is
    /// missing.
    pub record: Option<Vec<u8>>,
}

/// What became of a submitted item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Submitted {
    /// Queued into its vehicle's pipeline (logged first, on a durable session); its
    /// ticket will be answered.
    Queued,
    /// The session holds it already (same vehicle, stream id and a sequence up to the one
    /// held); skipped, and the ticket dropped.
    Duplicate,
}

/// The stated sizes of a camera frame's parts, width × height (`None`: the frame has no
/// such part), before anything is decoded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameSizes {
    /// The image's.
    pub image: Option<(u32, u32)>,
    /// The mask's.
    pub mask: Option<(u32, u32)>,
}

/// Whether a session takes ingest, and the counters its refusals go to.
#[derive(Debug)]
pub(super) struct Admission {
    session_id: String,
    closed: AtomicBool,
    /// The server is stopping: ingest is refused as unavailable, nothing is persisted.
    stopping: AtomicBool,
    metrics: Arc<ServiceMetrics>,
    max_map_bytes: usize,
}

/// What an item is checked against: the session's vehicles, its map's gauges, its log.
pub(super) struct Against<'a> {
    pub(super) vehicles: &'a VehicleTable,
    pub(super) map: MapGaugeValues,
    pub(super) durability: Option<&'a Durability>,
}

impl Admission {
    /// Admission to session `session_id`, open, refusing items once its map's voxels
    /// take `max_map_bytes`.
    pub(super) fn new(session_id: &str, metrics: Arc<ServiceMetrics>, max_map_bytes: usize) -> Self {
        Self {
            session_id: session_id.to_owned(),
            closed: AtomicBool::new(false),
            stopping: AtomicBool::new(false),
            metrics,
            max_map_bytes,
        }
    }

    /// Whether the session refuses ingest as closed.
    pub(super) fn is_closed(&self) -> bool {
        self.closed.load(Ordering::Acquire)
    }

    /// Refuses ingest from now on: the session is closed.
    pub(super) fn close(&self) {
        self.closed.store(true, Ordering::Release);
    }

    /// Whether the server is stopping.
    pub(super) fn is_stopping(&self) -> bool {
        self.stopping.load(Ordering::Acquire)
    }

    /// Refuses ingest as unavailable from now on: the server is stopping.
    pub(super) fn stop(&self) {
        self.stopping.store(true, Ordering::Release);
    }

    /// Counts a refusal of an item a transport could not hand in (too large, not
    /// decodable, a frame that does not fit): by reason, and in the vehicle's counters
    /// if it is registered.
    pub(super) fn refused_at_edge(
        &self,
        vehicles: &VehicleTable,
        vehicle_id: &str,
        refusal: Refusal,
    ) -> Refusal {
        vehicles.count_refused(vehicle_id);
        self.metrics.count_refused(refusal.reason);
        refusal
    }

    /// Checks a camera frame's sizes, as its message states them, against the vehicle's
    /// camera: what a transport asks before it decodes the image, so that an image cannot
    /// cost more than the rig's camera allows. Uncounted: the transport counts it.
    pub(super) fn check_stated_frame(
        &self,
        vehicles: &VehicleTable,
        vehicle_id: &str,
        sizes: FrameSizes,
    ) -> Result<(), Refusal> {
        let checked = vehicles.get(vehicle_id, |v| {
            check_frame_sizes(
                &v.rig,
                [("image", sizes.image), ("mask", sizes.mask)],
                "; not decoded",
            )
        });
        checked.unwrap_or_else(|| Err(self.unknown_vehicle(vehicle_id)))
    }

    fn unknown_vehicle(&self, vehicle_id: &str) -> Refusal {
        Refusal::new(
            RefusalReason::UnknownVehicle,
            format_args!(
                "session {:?} has no vehicle {:?}",
                self.session_id,
                shown(vehicle_id)
            ),
        )
    }

    /// Checks one item, logs it (on a durable session) and queues it into its vehicle's
    /// pipeline, waiting while the vehicle's queue is full. A refusal here dismisses the
    /// ticket and is counted; refusals later in the pipeline go to the ticket. An item
    /// the session holds already is skipped.
    pub(super) async fn submit(
        &self,
        against: Against<'_>,
        vehicle_id: &str,
        data: SensorData,
        origin: ItemOrigin,
        ticket: Option<ItemTicket>,
    ) -> Result<Submitted, Refusal> {
        let refuse = |refusal: Refusal, ticket: Option<ItemTicket>| {
            if let Some(ticket) = ticket {
                ticket.dismiss();
            }
            self.metrics.count_refused(refusal.reason);
            Err(refusal)
        };
        if let Err(refusal) = self.check_open(against.map) {
            return refuse(refusal, ticket);
        }
        let Some((queue, counters, rig, sending, held)) = against.vehicles.get(vehicle_id, |v| {
            (
                v.queue.clone(),
                Arc::clone(&v.counters),
                Arc::clone(&v.rig),
                Arc::clone(&v.sending),
                Arc::clone(&v.held),
            )
        }) else {
            return refuse(self.unknown_vehicle(vehicle_id), ticket);
        };
        let _cut = match against.durability {
            Some(durability) => Some(durability.hold_cut().await),
            None => None,
        };
        let _sending = sending.lock().await;
        {
            let held = held.lock().expect("held lock");
            if held.holds(&origin.stream_id, origin.sequence) {
                drop(held);
                if let Some(ticket) = ticket {
                    ticket.dismiss();
                }
                return Ok(Submitted::Duplicate);
            }
            let new_stream = !origin.stream_id.is_empty() && !held.sequences.contains_key(&origin.stream_id);
            if new_stream && held.sequences.len() >= MAX_STREAMS_PER_VEHICLE {
                drop(held);
                return refuse(
                    Refusal::new(
                        RefusalReason::Malformed,
                        format_args!(
                            "vehicle {vehicle_id:?} holds {MAX_STREAMS_PER_VEHICLE} stream ids, the most; reuse one of them for `stream_id`"
                        ),
                    ),
                    ticket,
                );
            }
        }
        self.metrics.count_received(data.kind());
        counters.received.fetch_add(1, Ordering::Relaxed);
        if let Err(refusal) = check_against_rig(&rig, &data) {
            counters.rejected.fetch_add(1, Ordering::Relaxed);
            return refuse(refusal, ticket);
        }
        let mut ticket = ticket;
        let ItemOrigin {
            stream_id,
            sequence,
            record,
        } = origin;
        if let Some(durability) = against.durability {
            let record =
                record.unwrap_or_else(|| LoggedItem::record(&stream_id, sequence, vehicle_id, &data));
            match durability.append(&record) {
                Ok(position) => {
                    if let Some(ticket) = ticket.as_mut() {
                        ticket.logged_at(position);
                    }
                }
                Err(error) => {
                    counters.rejected.fetch_add(1, Ordering::Relaxed);
                    return refuse(
                        Refusal::new(
                            RefusalReason::Unavailable,
                            format_args!("the session's log could not be written: {error}"),
                        ),
                        ticket,
                    );
                }
            }
        }
        held.lock().expect("held lock").hold(stream_id, sequence, &data);
        let job = VehicleJob::Item {
            data,
            received: Instant::now(),
            ticket,
        };
        if let Err(mpsc::error::SendError(job)) = queue.send(job).await {
            let ticket = match job {
                VehicleJob::Item { ticket, .. } => ticket,
                _ => None,
            };
            return refuse(
                Refusal::new(
                    RefusalReason::SessionClosed,
                    format_args!("session {:?} was deleted", self.session_id),
                ),
                ticket,
            );
        }
        Ok(Submitted::Queued)
    }

    /// The session takes items now: the server is not stopping, the session is open and
    /// its map has room.
    fn check_open(&self, map: MapGaugeValues) -> Result<(), Refusal> {
        if self.is_stopping() {
            return Err(Refusal::new(
                RefusalReason::Unavailable,
                "the server is stopping; send it again after it restarts",
            ));
        }
        if self.is_closed() {
            return Err(Refusal::new(
                RefusalReason::SessionClosed,
                format_args!("session {:?} is closed", self.session_id),
            ));
        }
        if map.memory_bytes >= self.max_map_bytes as u64 {
            self.metrics.limits.count(Limit::MapBytes, 1);
            let full = LimitReached::new(
                Limit::MapBytes,
                self.max_map_bytes,
                format_args!(
                    "session {:?}'s map holds {} bytes of voxels and takes no more (queries go on)",
                    self.session_id, map.memory_bytes
                ),
            );
            return Err(Refusal::new(RefusalReason::ResourceExhausted, full));
        }
        Ok(())
    }
}

/// Camera frames must fit the rig's camera.
fn check_against_rig(rig: &VehicleRig, data: &SensorData) -> Result<(), Refusal> {
    let SensorData::Camera { mask, image, .. } = data else {
        return Ok(());
    };
    let sizes = [
        ("mask", mask.as_ref().map(|m| (m.width(), m.height()))),
        ("image", image.as_ref().map(|i| (i.width(), i.height()))),
    ];
    check_frame_sizes(rig, sizes, "")
}

/// A camera frame's parts (name, width × height) against the rig's camera; `note` ends
/// the refusal's message.
fn check_frame_sizes(
    rig: &VehicleRig,
    sizes: [(&str, Option<(u32, u32)>); 2],
    note: &str,
) -> Result<(), Refusal> {
    let Some(camera) = &rig.camera else {
        return Err(Refusal::new(
            RefusalReason::Malformed,
            format_args!("rig {:?} has no camera; camera frames are refused", rig.name),
        ));
    };
    let expected = (camera.model().width(), camera.model().height());
    for (field, size) in sizes {
        if let Some(got) = size.filter(|s| *s != expected) {
            return Err(Refusal::new(
                RefusalReason::Malformed,
                format_args!(
                    "camera frame {field} is {} × {} pixels, the rig's camera is {} × {}{note}",
                    got.0, got.1, expected.0, expected.1
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::sensors::LabelImage;

    fn admission() -> (Admission, Arc<ServiceMetrics>) {
        let metrics = Arc::new(ServiceMetrics::default());
        (Admission::new("harbour", Arc::clone(&metrics), 1000), metrics)
    }

    fn refused(metrics: &ServiceMetrics, reason: RefusalReason) -> u64 {
        let at = RefusalReason::ALL.iter().position(|r| *r == reason).unwrap();
        metrics.refused()[at]
    }

    /// A stopping server refuses before a closed session, which refuses before a full
    /// map; each names what to do.
    #[test]
    fn an_item_is_refused_by_the_first_closed_door() {
        let (admission, metrics) = admission();
        let room = MapGaugeValues::default();
        let full = MapGaugeValues {
            memory_bytes: 1000,
            ..room
        };
        assert_eq!(admission.check_open(room), Ok(()));
        let refusal = admission.check_open(full).unwrap_err();
        assert_eq!(refusal.reason, RefusalReason::ResourceExhausted);
        assert!(
            refusal.message.contains("limits.max_map_bytes"),
            "{}",
            refusal.message
        );
        assert_eq!(
            metrics.limits.read()[Limit::ALL.iter().position(|l| *l == Limit::MapBytes).unwrap()],
            1,
            "counted as the map's bound"
        );
        admission.close();
        assert_eq!(
            admission.check_open(full).unwrap_err().reason,
            RefusalReason::SessionClosed
        );
        admission.stop();
        let refusal = admission.check_open(full).unwrap_err();
        assert_eq!(refusal.reason, RefusalReason::Unavailable);
        assert!(refusal.message.contains("stopping"), "{}", refusal.message);
    }

    /// A camera frame must be the rig camera's size, part by part; a rig without a camera
    /// takes none.
    #[test]
    fn a_camera_frame_must_fit_the_rig() {
        let mut rig = seamap_core::preset::tank_rig();
        let camera = rig.camera.as_ref().unwrap().model();
        let (w, h) = (camera.width(), camera.height());
        let frame = |mask_w| SensorData::Camera {
            stamp: 1.0,
            mask: Some(LabelImage::empty(mask_w, h).unwrap()),
            image: None,
        };
        assert_eq!(check_against_rig(&rig, &frame(w)), Ok(()));
        let refusal = check_against_rig(&rig, &frame(w + 1)).unwrap_err();
        assert_eq!(refusal.reason, RefusalReason::Malformed);
        assert_eq!(
            refusal.message,
            format!(
                "camera frame mask is {} × {h} pixels, the rig's camera is {w} × {h}",
                w + 1
            )
        );
        let stated = [("image", Some((w, h + 2))), ("mask", None)];
        let refusal = check_frame_sizes(&rig, stated, "; not decoded").unwrap_err();
        assert!(refusal.message.ends_with("; not decoded"), "{}", refusal.message);
        rig.camera = None;
        let refusal = check_against_rig(&rig, &frame(w)).unwrap_err();
        assert!(refusal.message.contains("has no camera"), "{}", refusal.message);
    }

    /// Refusals a transport makes before it can hand an item in are counted by reason,
    /// also for a vehicle the session does not have.
    #[test]
    fn a_refusal_at_the_edge_is_counted_once() {
        let (admission, metrics) = admission();
        let vehicles = VehicleTable::new("harbour", 4);
        let refusal = Refusal::new(RefusalReason::TooLarge, "too large");
        let back = admission.refused_at_edge(&vehicles, "nobody", refusal.clone());
        assert_eq!(back, refusal);
        assert_eq!(refused(&metrics, RefusalReason::TooLarge), 1);
        let unknown = admission
            .check_stated_frame(&vehicles, "nobody", FrameSizes::default())
            .unwrap_err();
        assert_eq!(unknown.reason, RefusalReason::UnknownVehicle);
        assert_eq!(
            refused(&metrics, RefusalReason::UnknownVehicle),
            0,
            "the caller counts it"
        );
    }
}
