//! One Foxglove client: `serverInfo` and `advertise` on connecting, then every 100 ms the
//! newest state of each subscribed channel that changed since it was last sent (poses
//! and pings as they come, the map at most every 0.5 s and at most a tenth of the time
//! its encoding takes). A client is never queued more than the message being sent: one
//! that reads slowly gets fewer, newer messages, and one that reads nothing for 30 s is
//! disconnected. Channels follow the sessions and vehicles: a session's are advertised
//! as the registry announces it ([`SessionRegistry::subscribe_created`]), and every
//! second the list is reconciled with the registry (new vehicles, deleted sessions
//! unadvertised, creations a lagging receiver missed). A client's close frame is echoed
//! (RFC 6455 §5.5.1) before the connection is dropped.
//!
//! [`SessionRegistry::subscribe_created`]: crate::session::SessionRegistry::subscribe_created
use std::collections::btree_map::Entry;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use axum::extract::ws::{CloseFrame, Message, WebSocket, close_code};
use seamap_core::formats::foxglove_messages::{frame_transform, sonar_image};
use tokio::sync::broadcast::error::RecvError;

use crate::api::foxglove::FoxgloveState;
use crate::api::foxglove::channels::{Source, map_frame, vehicle_frame, visible};
use crate::api::foxglove::protocol::{
    self, Channel, Level, Request, advertise, message_data, parse_request, status, unadvertise,
};
use crate::auth::Caller;
use crate::session::MappingSession;

/// How often subscriptions are looked at.
const TICK: Duration = Duration::from_millis(100);
/// How often the channel list is reconciled with the registry (new sessions do not
/// wait for it: they are advertised as they are created).
const RECONCILE: Duration = Duration::from_secs(1);
/// The shortest time between two map messages on one subscription.
const MAP_PERIOD: Duration = Duration::from_millis(500);
/// A map message goes at most every this many times its encoding's cost.
const MAP_COST_FACTOR: u32 = 10;
/// How long a send may wait for the client to read.
const SEND_TIMEOUT: Duration = Duration::from_secs(30);
/// How long echoing a client's close frame may take.
const CLOSE_TIMEOUT: Duration = Duration::from_secs(5);

#[derive(Debug, thiserror::Error)]
enum Ended {
    #[error("the WebSocket failed: {0}")]
    Socket(#[from] axum::Error),
    #[error("the client read nothing for {}s", SEND_TIMEOUT.as_secs())]
    Stalled,
}

/// A client's subscription and what it was last sent.
#[derive(Debug)]
struct Subscribed {
    id: u32,
    source: Source,
    /// The map version sent (map channels).
    version: Option<u64>,
    /// Per vehicle, the stamp sent (poses and pings).
    stamps: HashMap<Arc<str>, f64>,
    not_before: Instant,
}

/// Serves one client until it leaves, stalls, or the server stops.
pub(super) async fn serve(mut socket: WebSocket, state: FoxgloveState, caller: Caller) {
    match run(&mut socket, &state, &caller).await {
        Ok(()) => tracing::debug!(caller = caller.name(), "Foxglove client left"),
        Err(error) => tracing::info!(caller = caller.name(), %error, "Foxglove client dropped"),
    }
}

async fn run(socket: &mut WebSocket, state: &FoxgloveState, caller: &Caller) -> Result<(), Ended> {
    send(
        socket,
        Message::Text(protocol::server_info(&state.server_id).into()),
    )
    .await?;
    let mut channels: HashMap<u32, (Channel, Source)> = HashMap::new();
    let mut subscriptions: BTreeMap<u32, Subscribed> = BTreeMap::new();
    // Subscribed before the first advertise, so that no session created after it is missed.
    let mut created = state.registry.subscribe_created();
    let mut announcing = true;
    refresh(socket, state, caller, &mut channels, &mut subscriptions, true).await?;
    let mut reconcile = tokio::time::interval_at(tokio::time::Instant::now() + RECONCILE, RECONCILE);
    reconcile.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut stopping = state.registry.stopping();
    let stopped = async move {
        let _ = stopping.wait_for(|stop| *stop).await;
    };
    let mut stopped = std::pin::pin!(stopped);
    loop {
        tokio::select! {
            message = socket.recv() => match message {
                None => return Ok(()),
                Some(Ok(Message::Close(_))) => {
                    echo_close(socket).await;
                    return Ok(());
                }
                Some(Err(error)) => return Err(error.into()),
                Some(Ok(Message::Text(text))) => {
                    take_request(socket, text.as_str(), &channels, &mut subscriptions).await?;
                }
                Some(Ok(Message::Binary(_))) => {
                    let refusal = "this server takes no binary messages: it offers no clientPublish, services or assets";
                    send(socket, Message::Text(status(Level::Error, refusal).into())).await?;
                }
                Some(Ok(_)) => {} // pings are answered by the socket
            },
            announced = created.recv(), if announcing => {
                match announced {
                    // A session this caller may not read advertises nothing.
                    Ok(_) | Err(RecvError::Lagged(_)) => {}
                    Err(RecvError::Closed) => {
                        announcing = false;
                        continue;
                    }
                }
                refresh(socket, state, caller, &mut channels, &mut subscriptions, false).await?;
            }
            _ = reconcile.tick() => {
                refresh(socket, state, caller, &mut channels, &mut subscriptions, false).await?;
            }
            _ = tick.tick() => {
                for subscription in subscriptions.values_mut() {
                    publish(socket, state, subscription).await?;
                }
            }
            () = &mut stopped => {
                let frame = CloseFrame { code: close_code::AWAY, reason: "the server is stopping".into() };
                let _ = send(socket, Message::Close(Some(frame))).await;
                return Ok(());
            }
        }
    }
}

/// Sends the reply to the client's close frame, which the socket queued on receiving it
/// (echoing its code), and so completes the closing handshake: the socket writes what it
/// queued when next read, and ends there.
async fn echo_close(socket: &mut WebSocket) {
    match tokio::time::timeout(CLOSE_TIMEOUT, socket.recv()).await {
        Ok(None) => {}
        Ok(Some(Err(error))) => tracing::debug!(%error, "echoing a Foxglove client's close frame"),
        Ok(Some(Ok(_))) | Err(_) => tracing::debug!("a Foxglove client's close was not completed"),
    }
}

/// Advertises the channels that appeared and unadvertises those gone (dropping their
/// subscriptions); the `first` advertise goes even without channels, as the protocol
/// wants one on connecting.
async fn refresh(
    socket: &mut WebSocket,
    state: &FoxgloveState,
    caller: &Caller,
    channels: &mut HashMap<u32, (Channel, Source)>,
    subscriptions: &mut BTreeMap<u32, Subscribed>,
    first: bool,
) -> Result<(), Ended> {
    state.maps.retain_open(&state.registry);
    let now = visible(&state.registry, caller, &state.channel_ids);
    let mut gone: Vec<u32> = channels
        .keys()
        .filter(|id| !now.contains_key(id))
        .copied()
        .collect();
    gone.sort_unstable();
    let mut new: Vec<&Channel> = now
        .iter()
        .filter(|(id, _)| !channels.contains_key(id))
        .map(|(_, (channel, _))| channel)
        .collect();
    new.sort_by_key(|c| c.id);
    if !gone.is_empty() {
        subscriptions.retain(|_, s| now.values().any(|(_, source)| *source == s.source));
        send(socket, Message::Text(unadvertise(&gone).into())).await?;
    }
    if first || !new.is_empty() {
        send(socket, Message::Text(advertise(&new).into())).await?;
    }
    *channels = now;
    Ok(())
}

async fn take_request(
    socket: &mut WebSocket,
    text: &str,
    channels: &HashMap<u32, (Channel, Source)>,
    subscriptions: &mut BTreeMap<u32, Subscribed>,
) -> Result<(), Ended> {
    let mut problems = Vec::new();
    match parse_request(text) {
        Err(error) => problems.push((Level::Error, error.to_string())),
        Ok(Request::Subscribe { subscriptions: asked }) => {
            for s in asked {
                let Some((_, source)) = channels.get(&s.channel_id) else {
                    let problem = format!("subscribe: no channel {} is advertised", s.channel_id);
                    problems.push((Level::Error, problem));
                    continue;
                };
                match subscriptions.entry(s.id) {
                    Entry::Occupied(_) => {
                        let problem = format!("subscribe: subscription id {} is in use", s.id);
                        problems.push((Level::Error, problem));
                    }
                    Entry::Vacant(slot) => {
                        slot.insert(Subscribed {
                            id: s.id,
                            source: source.clone(),
                            version: None,
                            stamps: HashMap::new(),
                            not_before: Instant::now(),
                        });
                    }
                }
            }
        }
        Ok(Request::Unsubscribe { subscription_ids }) => {
            for id in subscription_ids {
                if subscriptions.remove(&id).is_none() {
                    problems.push((Level::Warning, format!("unsubscribe: no subscription {id}")));
                }
            }
        }
    }
    for (level, problem) in problems {
        send(socket, Message::Text(status(level, &problem).into())).await?;
    }
    Ok(())
}

/// Sends what changed on `subscription` since it was last sent.
async fn publish(
    socket: &mut WebSocket,
    state: &FoxgloveState,
    subscription: &mut Subscribed,
) -> Result<(), Ended> {
    let Ok(session) = state.registry.get(subscription.source.session()) else {
        return Ok(()); // gone: the next refresh unadvertises it
    };
    let mut payloads = Vec::new();
    match &subscription.source {
        Source::Voxels { .. } | Source::Occupied { .. } => {
            if subscription.version == Some(session.map_version()) || Instant::now() < subscription.not_before
            {
                return Ok(());
            }
            let schema = subscription.source.schema();
            let encoded = state
                .maps
                .get(&session, schema, newest_pose_stamp(&session))
                .await;
            subscription.version = Some(encoded.version);
            subscription.not_before = Instant::now() + MAP_PERIOD.max(encoded.cost * MAP_COST_FACTOR);
            payloads.push(encoded.payload);
        }
        Source::Poses { session: id } => {
            for vehicle in session.vehicle_ids() {
                let Ok(Some((stamp, pose))) = session.latest_pose(&vehicle) else {
                    continue;
                };
                if subscription.stamps.get(&vehicle) == Some(&stamp) {
                    continue;
                }
                let message = frame_transform(stamp, &map_frame(id), &vehicle_frame(id, &vehicle), &pose);
                payloads.push(Arc::new(message.to_string().into_bytes()));
                subscription.stamps.insert(vehicle, stamp);
            }
        }
        Source::Sonar {
            session: id,
            vehicle,
            role,
        } => {
            let Ok(pings) = session.watch_pings(vehicle) else {
                return Ok(());
            };
            let Some(ping) = pings.get(*role) else {
                return Ok(());
            };
            if subscription.stamps.get(vehicle) != Some(&ping.stamp()) {
                let message = sonar_image(&ping, &vehicle_frame(id, vehicle));
                payloads.push(Arc::new(message.to_string().into_bytes()));
                subscription.stamps.insert(Arc::clone(vehicle), ping.stamp());
            }
        }
    }
    for payload in payloads {
        let frame = message_data(subscription.id, now_ns(), &payload);
        send(socket, Message::Binary(frame.into())).await?;
    }
    Ok(())
}

/// The newest pose any of the session's vehicles reported (the map messages' stamp).
fn newest_pose_stamp(session: &MappingSession) -> f64 {
    session
        .vehicle_ids()
        .iter()
        .filter_map(|v| session.latest_pose(v).ok().flatten())
        .map(|(stamp, _)| stamp)
        .fold(0.0, f64::max)
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

async fn send(socket: &mut WebSocket, message: Message) -> Result<(), Ended> {
    match tokio::time::timeout(SEND_TIMEOUT, socket.send(message)).await {
        Ok(result) => Ok(result?),
        Err(_) => Err(Ended::Stalled),
    }
}
