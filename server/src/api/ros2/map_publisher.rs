//! A session's map out to ROS 2: `octomap_msgs/Octomap` on `/seamap/<session>/octomap`
//! and a `sensor_msgs/PointCloud2` of the occupied voxels on
//! `/seamap/<session>/occupied_cloud` (a `-` in the session id becomes `_`, ROS names
//! allow no `-`), with rmw_zenoh's publisher tokens and attachments. Published at the
//! bindings' `map_rate_hz` when the map changed, and whenever a subscriber appears (a
//! late RViz gets the map without waiting for the next change). Congestion drops rather
//! than blocks: a slow subscriber never holds the server; the next change carries all.

use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use seamap_ros2::map_messages::{occupied_cloud, octomap};
use seamap_ros2::msg::{Octomap, PointCloud2, RosMessage, Time};
use seamap_ros2::rmw_zenoh::{Attachment, EntityKind, HashMatch, RosNode, gid_of, topic_key};
use zenoh::qos::CongestionControl;

use super::EntityIds;
use crate::session::MappingSession;

/// The depth seamap's map publishers announce.
const QOS_DEPTH: u32 = 1;

/// The ROS topic names of a session's map: the OctoMap and the occupied cloud.
pub fn map_topics(session_id: &str) -> [String; 2] {
    let name = session_id.replace('-', "_");
    [
        format!("/seamap/{name}/octomap"),
        format!("/seamap/{name}/occupied_cloud"),
    ]
}

struct Output {
    publisher: zenoh::pubsub::Publisher<'static>,
    _token: zenoh::liveliness::LivelinessToken,
    gid: [u8; 16],
    sequence: i64,
    matched: bool,
}

impl Output {
    async fn put(&mut self, payload: Vec<u8>) {
        self.sequence += 1;
        let attachment = Attachment {
            sequence: self.sequence,
            source_timestamp: now().as_nanos(),
            gid: self.gid,
        };
        if let Err(error) = self.publisher.put(payload).attachment(attachment.encode()).await {
            tracing::debug!(%error, "a map message was not published");
        }
    }

    /// Whether a subscriber appeared since the last look.
    async fn newly_matched(&mut self) -> bool {
        let matching = self
            .publisher
            .matching_status()
            .await
            .map(|s| s.matching())
            .unwrap_or(false);
        let fresh = matching && !self.matched;
        self.matched = matching;
        fresh
    }
}

fn now() -> Time {
    let ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
        .as_nanos();
    Time::from_nanos(i64::try_from(ns).unwrap_or(i64::MAX)).unwrap_or_default()
}

/// Publishes the session's map until aborted.
pub(super) async fn run(
    zenoh: zenoh::Session,
    node: RosNode,
    ids: Arc<EntityIds>,
    session: Arc<MappingSession>,
    rate_hz: f64,
    frame: String,
) {
    let [octomap_topic, cloud_topic] = map_topics(session.id());
    let mut outputs = Vec::new();
    for (topic, type_name) in [
        (&octomap_topic, Octomap::TYPE_NAME),
        (&cloud_topic, PointCloud2::TYPE_NAME),
    ] {
        let key = topic_key(node.domain, topic, type_name, HashMatch::Exact);
        let publisher = match zenoh
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Drop)
            .await
        {
            Ok(p) => p,
            Err(error) => {
                tracing::error!(%error, key, "could not declare a ROS 2 map publisher");
                return;
            }
        };
        let token = node.entity_token(ids.next(), EntityKind::Publisher, topic, type_name, QOS_DEPTH);
        let gid = gid_of(&token);
        let token = match zenoh.liveliness().declare_token(token).await {
            Ok(t) => t,
            Err(error) => {
                tracing::error!(%error, topic, "could not announce a ROS 2 map publisher");
                return;
            }
        };
        tracing::info!(session = %session.id(), key, "publishing the map to ROS 2");
        outputs.push(Output {
            publisher,
            _token: token,
            gid,
            sequence: 0,
            matched: false,
        });
    }
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate_hz));
    let mut published = None;
    loop {
        tick.tick().await;
        let version = session.map_version();
        let mut fresh = false;
        for output in &mut outputs {
            fresh |= output.newly_matched().await;
        }
        if published == Some(version) && !fresh {
            continue;
        }
        let stamp = now();
        let tree = session.octomap_binary_data().await;
        let cloud = session.occupied_voxels().await;
        let (data, resolution) = tree.value;
        outputs[0]
            .put(octomap(stamp, &frame, resolution, data).to_cdr())
            .await;
        outputs[1]
            .put(occupied_cloud(stamp, &frame, cloud.value.centres()).to_cdr())
            .await;
        published = Some(version);
    }
}
