"""Plays a rosbag2 MCAP bag as a ROS 2 node on rmw_zenoh would publish it, with
eclipse-zenoh and nothing of seamap's: a node liveliness token and one publisher token per
topic (`@ros2_lv/...`), every message put on `<domain>/<topic>/<dds type>/<RIHS01 hash>`
(the hash from the `rosbags` type store) with rmw_zenoh's 33-byte attachment (sequence,
source timestamp, GID), reliable with blocking congestion control, in the bag's order.

`/tf_static` goes first, as rmw_zenoh publishes a transient-local topic (tf2's static
broadcaster's QoS: reliable, transient local, keep last 1): through a zenoh-ext
AdvancedPublisher with a cache of 1, publisher detection and heartbeat miss detection, so
that a subscriber joining later gets it from the cache. Then it waits until a
subscriber's liveliness token (`MS`) is seen for every other topic, as `ros2 topic info`
would list it, and prints them.

Other topics are published with rmw_zenoh's default QoS (reliable, volatile, keep last
10), which rmw_zenoh sends with *dropping* congestion control; `--qos keep-all` publishes
as a keep-all publisher, which rmw_zenoh sends with blocking congestion control.
`--speed X` paces the messages at X times the bag's clock (default: as fast as they go).

The session is opened as rmw_zenoh opens a node's: from the file in
ZENOH_SESSION_CONFIG_URI when it is set (rmw_zenoh's DEFAULT_RMW_ZENOH_SESSION_CONFIG.json5)
with ENDPOINT as its connect endpoint, then ZENOH_CONFIG_OVERRIDE's `key=value;...`
applied (rmw_zenoh's own override variable); else a plain peer connecting to ENDPOINT.
With ROS_DISTRO=humble, keys and tokens carry Humble's `TypeHashNotSupported` in place of
type hashes.

Usage: rmw_zenoh_node.py BAG.mcap ENDPOINT [DOMAIN] [--tf-only SECONDS] [--qos keep-last|keep-all]
       [--speed X]
Prints JSON: {"published": N, "seconds": S, "span_ns": [first, last] (the bag's log times),
"subscribers": {topic: [token, ...]}}. With
--tf-only it publishes only /tf_static, prints {"tf_static": N} and holds it SECONDS
before leaving.
"""
import hashlib
import json
import os
import struct
import sys
import time

import zenoh
import zenoh.ext
from mcap.reader import make_reader

from make_bag import typestore

QOS = "1:2:1,10:,:,:,,"  # reliable, volatile, keep last 10
QOS_KEEP_ALL = "1:2:2,10:,:,:,,"  # reliable, volatile, keep all
QOS_TF_STATIC = "1:1:1,1:,:,:,,"  # reliable, transient local, keep last 1


def type_hash(store, typename):
    """The type hash rmw_zenoh writes in keys and tokens: the RIHS01 hash from the `rosbags`
    type store, or on Humble (ROS_DISTRO=humble, as ROS sets it) `TypeHashNotSupported`."""
    if os.environ.get("ROS_DISTRO") == "humble":
        return "TypeHashNotSupported"
    return store.hash_rihs01(typename)


def mangle(name):
    return name.replace("/", "%") if name else "%"


def dds(typename):
    package, name = typename.rsplit("/", 1)
    return f"{package.replace('/', '::')}::dds_::{name}_"


def peer_config(endpoint):
    """A node's Zenoh session connecting to `endpoint`: rmw_zenoh's session configuration
    when ZENOH_SESSION_CONFIG_URI names it (then ZENOH_CONFIG_OVERRIDE, as rmw_zenoh reads
    them), else a peer with multicast scouting off (as rmw_zenoh's default). It logs in as
    SEAMAP_ZENOH_USER with SEAMAP_ZENOH_PASSWORD when they are set (a server with
    zenoh.auth), and trusts the CAs in SEAMAP_CA for a tls/ endpoint."""
    if os.environ.get("ZENOH_SESSION_CONFIG_URI"):
        config = zenoh.Config.from_file(os.environ["ZENOH_SESSION_CONFIG_URI"])
        config.insert_json5("connect/endpoints", json.dumps([endpoint]))
        for override in filter(None, os.environ.get("ZENOH_CONFIG_OVERRIDE", "").split(";")):
            key, value = override.split("=", 1)
            config.insert_json5(key.strip(), value.strip())
    else:
        config = zenoh.Config()
        config.insert_json5("mode", '"peer"')
        config.insert_json5("connect/endpoints", json.dumps([endpoint]))
        config.insert_json5("scouting/multicast/enabled", "false")
    if os.environ.get("SEAMAP_ZENOH_USER"):
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(os.environ["SEAMAP_ZENOH_USER"]))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(os.environ["SEAMAP_ZENOH_PASSWORD"]))
    if os.environ.get("SEAMAP_CA"):
        config.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(os.environ["SEAMAP_CA"]))
    return config


def main():
    args = sys.argv[1:]

    def option(name, default):
        if name not in args:
            return default
        at = args.index(name)
        value = args[at + 1]
        del args[at:at + 2]
        return value

    tf_only = option("--tf-only", None)
    tf_only = float(tf_only) if tf_only is not None else None
    keep_all = option("--qos", "keep-last") == "keep-all"
    speed = float(option("--speed", "0"))
    bag, endpoint = args[0], args[1]
    domain = int(args[2]) if len(args) > 2 else 0
    store = typestore()
    config = peer_config(endpoint)
    with open(bag, "rb") as f:
        messages = [(c.topic, s.name, m.data, m.log_time) for s, c, m in make_reader(f).iter_messages()]
    topics = {}
    for topic, typename, _, _ in messages:
        topics.setdefault(topic, typename)
    with zenoh.open(config) as z:
        zid = str(z.info.zid())
        node = f"@ros2_lv/{domain}/{zid}/0/0/NN/%/%/player"
        tokens = [z.liveliness().declare_token(node)]
        publishers, sequence, gid = {}, {}, {}
        for k, (topic, typename) in enumerate(sorted(topics.items()), start=1):
            rihs = type_hash(store, typename)
            key = f"{domain}/{topic.strip('/')}/{dds(typename)}/{rihs}"
            latched = topic == "/tf_static"
            qos = QOS_TF_STATIC if latched else (QOS_KEEP_ALL if keep_all else QOS)
            token = (f"@ros2_lv/{domain}/{zid}/0/{k}/MP/%/%/player/{mangle(topic)}/{dds(typename)}/{rihs}/{qos}")
            tokens.append(z.liveliness().declare_token(token))
            if latched:
                publishers[topic] = zenoh.ext.declare_advanced_publisher(
                    z, key, congestion_control=zenoh.CongestionControl.BLOCK,
                    reliability=zenoh.Reliability.RELIABLE, cache=zenoh.ext.CacheConfig(max_samples=1),
                    publisher_detection=True,
                    sample_miss_detection=zenoh.ext.MissDetectionConfig(sporadic_heartbeat=1.0))
            else:
                # rmw_zenoh blocks only for keep-all publishers; keep-last ones drop.
                congestion = zenoh.CongestionControl.BLOCK if keep_all else zenoh.CongestionControl.DROP
                publishers[topic] = z.declare_publisher(
                    key, congestion_control=congestion, reliability=zenoh.Reliability.RELIABLE)
            sequence[topic] = 0
            gid[topic] = hashlib.sha256(token.encode()).digest()[:16]  # any 16 bytes unique to the publisher

        def put(topic, data):
            sequence[topic] += 1
            attachment = struct.pack("<qqB", sequence[topic], time.time_ns(), 16) + gid[topic]
            publishers[topic].put(data, attachment=attachment)

        latched = [data for topic, _, data, _ in messages if topic == "/tf_static"]
        for data in latched:
            put("/tf_static", data)
        if tf_only is not None:
            print(json.dumps({"tf_static": len(latched)}), flush=True)
            time.sleep(tf_only)
            del tokens
            return
        # Wait for seamap's subscriptions to be announced, as the ROS graph would show them.
        subscribers = {}
        deadline = time.time() + 20
        while time.time() < deadline:
            subscribers = {}
            for reply in z.liveliness().get(f"@ros2_lv/{domain}/**", timeout=2.0):
                if reply.ok is None:
                    continue
                parts = str(reply.ok.key_expr).split("/")
                if len(parts) > 9 and parts[5] == "MS":
                    subscribers.setdefault(parts[9].replace("%", "/"), []).append(str(reply.ok.key_expr))
            if all(t in subscribers for t in topics if t != "/tf_static"):
                break
            time.sleep(0.2)
        time.sleep(0.5)  # let the subscriptions' routes settle
        started = time.monotonic()
        first = min((t for _, _, _, t in messages), default=0)
        for topic, _, data, log_time in messages:
            if topic == "/tf_static":
                continue
            if speed > 0:
                due = started + (log_time - first) * 1e-9 / speed
                time.sleep(max(0.0, due - time.monotonic()))
            put(topic, data)
        seconds = time.monotonic() - started
        time.sleep(1.0)  # what is in flight reaches the server before the session closes
        last = max((t for _, _, _, t in messages), default=0)
        print(json.dumps({"published": len(messages), "seconds": seconds, "span_ns": [first, last],
                          "subscribers": subscribers}))
        del tokens


if __name__ == "__main__":
    main()
