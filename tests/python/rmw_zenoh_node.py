"""Plays a rosbag2 MCAP bag as a ROS 2 node on rmw_zenoh would publish it, with
eclipse-zenoh and nothing of seamap's: a node liveliness token and one publisher token per
topic (`@ros2_lv/...`), every message put on `<domain>/<topic>/<dds type>/<RIHS01 hash>`
(the hash from the `rosbags` type store) with rmw_zenoh's 33-byte attachment (sequence,
source timestamp, GID), reliable with blocking congestion control, in the bag's order.

Before publishing it waits until a subscriber's liveliness token (`MS`) is seen for every
topic, as `ros2 topic info` would list it, and prints them.

Usage: rmw_zenoh_node.py BAG.mcap ENDPOINT [DOMAIN]
Prints JSON: {"published": N, "subscribers": {topic: [token, ...]}}.
"""
import hashlib
import json
import struct
import sys
import time

import zenoh
from mcap.reader import make_reader

from make_bag import typestore

QOS = "1:2:1,10:,:,:,,"  # reliable, volatile, keep last 10


def mangle(name):
    return name.replace("/", "%") if name else "%"


def dds(typename):
    package, name = typename.rsplit("/", 1)
    return f"{package.replace('/', '::')}::dds_::{name}_"


def peer_config(endpoint):
    """A Zenoh peer connecting to `endpoint`, multicast scouting off (as rmw_zenoh's default)."""
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def main():
    bag, endpoint = sys.argv[1], sys.argv[2]
    domain = int(sys.argv[3]) if len(sys.argv) > 3 else 0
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
            rihs = store.hash_rihs01(typename)
            key = f"{domain}/{topic.strip('/')}/{dds(typename)}/{rihs}"
            token = (f"@ros2_lv/{domain}/{zid}/0/{k}/MP/%/%/player/{mangle(topic)}/{dds(typename)}/{rihs}/{QOS}")
            tokens.append(z.liveliness().declare_token(token))
            publishers[topic] = z.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
            sequence[topic] = 0
            gid[topic] = hashlib.sha256(token.encode()).digest()[:16]  # any 16 bytes unique to the publisher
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
        for topic, _, data, log_time in messages:
            sequence[topic] += 1
            attachment = struct.pack("<qqB", sequence[topic], time.time_ns(), 16) + gid[topic]
            publishers[topic].put(data, attachment=attachment)
        time.sleep(1.0)  # what is in flight reaches the server before the session closes
        print(json.dumps({"published": len(messages), "subscribers": subscribers}))
        del tokens


if __name__ == "__main__":
    main()
