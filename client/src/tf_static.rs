//! A vehicle's rig filled from its `/tf_static` before it registers: out of a bag (its
//! first 10 s), or live from the robot, read as a ROS 2 node on rmw_zenoh reads a
//! transient-local topic (the publishers' caches, queried as a late joiner).

use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use seamap_ros2::binding::Ros2Binding;
use seamap_ros2::msg::{RosMessage, TFMessage, TransformStamped};
use seamap_ros2::rmw_zenoh::{parse_topic_key, topic_key};
use seamap_ros2::tf_rig::{FilledRigToml, keep_latest, rig_toml_with_tf};
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig};

/// The rig file at `rig`, filled (and checked) from `transforms`; `source` names where
/// they came from in errors.
pub fn fill_rig(
    rig: &Path,
    binding: &Ros2Binding,
    transforms: &[TransformStamped],
    source: &str,
) -> anyhow::Result<FilledRigToml> {
    let text = std::fs::read_to_string(rig).with_context(|| format!("reading {}", rig.display()))?;
    rig_toml_with_tf(&text, &rig.display().to_string(), binding, transforms)
        .with_context(|| format!("{} and {source}'s {}", rig.display(), binding.tf.static_topic))
}

/// The static transforms the robot's publishers hold on the binding's `[tf]
/// static_topic`, each child frame's latest, gathered for `wait` through the Zenoh
/// `endpoint` (the robot's router, `tcp/<robot>:7447`). Publishers that cache the topic
/// (rmw_zenoh does for transient-local QoS, as tf2's static broadcaster asks) answer the
/// history query, including those that appear during the wait; a message that does not
/// decode is an error naming topic, type and field.
pub async fn robot_static_transforms(
    endpoint: &str,
    login: &seamap_client::ZenohLogin,
    binding: &Ros2Binding,
    wait: Duration,
) -> anyhow::Result<Vec<TransformStamped>> {
    let zenoh = seamap_client::zenoh_peer(endpoint, login).await?;
    let rmw = &binding.rmw_zenoh;
    let topic = &binding.tf.static_topic;
    let key = topic_key(rmw.domain_id, topic, TFMessage::TYPE_NAME, rmw.hash_match());
    let subscriber = zenoh
        .declare_subscriber(&key)
        .history(HistoryConfig::default().detect_late_publishers())
        .await
        .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
    let deadline = tokio::time::Instant::now() + wait;
    let mut transforms = Vec::new();
    while let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, subscriber.recv_async()).await {
        let type_name = parse_topic_key(sample.key_expr().as_str())
            .map_or_else(|| TFMessage::TYPE_NAME.to_owned(), |(_, t)| t);
        let message = TFMessage::from_cdr(&sample.payload().to_bytes())
            .map_err(|e| seamap_ros2::Ros2Error::in_field(topic, &type_name, e))?;
        keep_latest(&mut transforms, message.transforms);
    }
    drop(subscriber);
    zenoh
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("leaving Zenoh: {e}"))?;
    Ok(transforms)
}
