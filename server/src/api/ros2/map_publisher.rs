//! A session's map out to ROS 2: `octomap_msgs/Octomap` on `/seamap/<session>/octomap`
//! and a `sensor_msgs/PointCloud2` of the occupied voxels on
//! `/seamap/<session>/occupied_cloud` (the session's [`ros_name`]), with rmw_zenoh's
//! publisher tokens and attachments. Published at the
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

/// A session's name in ROS topic names: its id with each `-` as `_` (ROS names have no
/// `-`), and `s_` before an id that starts with a digit (no ROS name token may). Ids that
/// differ only there (`dive-a` and `dive_a`, `2024` and `s_2024`) share a name: the
/// first of them in id order publishes, and the others are logged as not published.
pub fn ros_name(session_id: &str) -> String {
    let name = session_id.replace('-', "_");
    if name.starts_with(|c: char| c.is_ascii_digit()) {
        format!("s_{name}")
    } else {
        name
    }
}

/// The ROS topic names of a session's map: the OctoMap and the occupied cloud.
pub fn map_topics(session_id: &str) -> [String; 2] {
    let name = ros_name(session_id);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A ROS 2 topic name token: letters, digits and underscores, not starting with a
    /// digit (rcl's topic name rules).
    fn is_ros_token(token: &str) -> bool {
        token.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
            && token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    }

    #[test]
    fn every_session_id_makes_valid_ros_names() {
        assert_eq!(ros_name("harbour"), "harbour");
        assert_eq!(ros_name("dive-a"), "dive_a");
        assert_eq!(ros_name("2024_dive"), "s_2024_dive");
        assert_eq!(
            map_topics("2024-dive"),
            [
                "/seamap/s_2024_dive/octomap",
                "/seamap/s_2024_dive/occupied_cloud"
            ]
        );
        // Every id the server accepts: letters, digits, '-' and '_', 1 to 64 of them.
        let alphabet: Vec<char> = ('a'..='z')
            .chain('A'..='Z')
            .chain('0'..='9')
            .chain(['-', '_'])
            .collect();
        let mut rng = seamap_core::rng::SeededRng::new(26);
        for _ in 0..10_000 {
            let len = 1 + (rng.uniform() * 64.0) as usize;
            let id: String = (0..len.min(64))
                .map(|_| alphabet[((rng.uniform() * alphabet.len() as f64) as usize).min(alphabet.len() - 1)])
                .collect();
            let name = ros_name(&id);
            assert!(is_ros_token(&name), "{id} → {name}");
            for topic in map_topics(&id) {
                assert!(topic.split('/').skip(1).all(is_ros_token), "{id} → {topic}");
            }
        }
    }
}
