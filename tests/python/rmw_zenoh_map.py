"""A ROS 2 node on rmw_zenoh, in Python with eclipse-zenoh, listening to the map a seamap
session publishes: `octomap_msgs/Octomap` on /seamap/<session>/octomap and the occupied
`sensor_msgs/PointCloud2` on /seamap/<session>/occupied_cloud, decoded with `rosbags`.
It writes the Octomap's data as a .bt file (OctoMap's text header, then the data) that
OctoMap's own tools load.

It subscribes as rmw_zenoh subscribes with a map's QoS (REP 2003: reliable, transient
local, keep last 1): a zenoh-ext AdvancedSubscriber that queries the publishers' caches
for history, including publishers it detects later; `--volatile` subscribes as a
volatile subscription does, with a plain subscriber. The session is opened as
`rmw_zenoh_node.py` opens one (rmw_zenoh's session configuration when
ZENOH_SESSION_CONFIG_URI names it; Humble's keys with ROS_DISTRO=humble).

With `--grid NAME` it takes the session's depth band NAME instead, the
`nav_msgs/OccupancyGrid` on /seamap/<session>/grid/NAME, and prints {"grid": {...}}: its
size, resolution, origin, frame, and how many cells hold each value.

With `--slice NAME` it takes the clearance slice NAME, the `PointCloud2` (x, y, z,
distance) on /seamap/<session>/distance_slice/NAME, and prints {"slice": {...}}: its point
count and fields, and a few points as [x, y, z, distance] (`null` for +inf).

Usage: rmw_zenoh_map.py ENDPOINT SESSION OUT.bt [DOMAIN] [--volatile] [--hold SECONDS]
       [--grid NAME | --slice NAME]
Prints JSON: {"octomap": {...}, "cloud": {...}, "waited_s": S}, S the seconds from the
subscription to both messages; with --hold it stays subscribed SECONDS after printing.
"""
import json
import struct
import sys
import threading
import time

import zenoh

from make_bag import typestore
import zenoh.ext

from rmw_zenoh_node import QOS, QOS_TF_STATIC, dds, mangle, peer_config, type_hash

OCTOMAP, CLOUD = "octomap_msgs/msg/Octomap", "sensor_msgs/msg/PointCloud2"
GRID = "nav_msgs/msg/OccupancyGrid"


def count_nodes(data):
    """Nodes of an OctoMap binary tree: each inner node is two bytes of 2-bit child codes
    (01 free leaf, 10 occupied leaf, 11 inner node), depth first."""
    at = 0

    def node():
        nonlocal at
        bits = data[at] | data[at + 1] << 8
        at += 2
        n = 1
        for i in range(8):
            code = bits >> (2 * i) & 3
            n += node() if code == 3 else int(code != 0)
        return n

    return node() if data else 0


def main():
    args = sys.argv[1:]
    volatile = "--volatile" in args
    if volatile:
        args.remove("--volatile")
    hold = 0.0
    if "--hold" in args:
        at = args.index("--hold")
        hold = float(args[at + 1])
        del args[at:at + 2]
    grid = None
    if "--grid" in args:
        at = args.index("--grid")
        grid = args[at + 1]
        del args[at:at + 2]
    slice_name = None
    if "--slice" in args:
        at = args.index("--slice")
        slice_name = args[at + 1]
        del args[at:at + 2]
    endpoint, session, out = args[0], args[1], args[2]
    domain = int(args[3]) if len(args) > 3 else 0
    store = typestore()
    config = peer_config(endpoint)
    # The session id as a ROS name (docs/ros2.md): `-` as `_`, `s_` before a leading digit.
    name = session.replace("-", "_")
    if name[:1].isdigit():
        name = "s_" + name
    received, done = {}, threading.Event()
    with zenoh.open(config) as z:
        zid = str(z.info.zid())
        tokens = [z.liveliness().declare_token(f"@ros2_lv/{domain}/{zid}/0/0/NN/%/%/listener")]
        subscribers = []
        if grid:
            wanted = [(f"/seamap/{name}/grid/{grid}", GRID)]
        elif slice_name:
            wanted = [(f"/seamap/{name}/distance_slice/{slice_name}", CLOUD)]
        else:
            wanted = [(f"/seamap/{name}/octomap", OCTOMAP), (f"/seamap/{name}/occupied_cloud", CLOUD)]
        for k, (topic, typename) in enumerate(wanted, start=1):
            rihs = type_hash(store, typename)
            key = f"{domain}/{topic.strip('/')}/{dds(typename)}/{rihs}"
            qos = QOS if volatile else QOS_TF_STATIC  # transient local, keep last 1

            def take(sample, typename=typename):
                attachment = sample.attachment.to_bytes() if sample.attachment is not None else b""
                received.setdefault(typename, (sample.payload.to_bytes(), attachment))
                if len(received) == len(wanted):
                    done.set()

            if volatile:
                subscribers.append(z.declare_subscriber(key, take))
            else:
                subscribers.append(zenoh.ext.declare_advanced_subscriber(
                    z, key, take, history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
                    recovery=zenoh.ext.RecoveryConfig(heartbeat=True), subscriber_detection=True))
            # The token after the subscriber, as rmw_zenoh orders them.
            tokens.append(z.liveliness().declare_token(
                f"@ros2_lv/{domain}/{zid}/0/{k}/MS/%/%/listener/{mangle(topic)}/{dds(typename)}/{rihs}/{qos}"))
        subscribed = time.monotonic()
        if not done.wait(30):
            sys.exit(f"no map within 30 s; received {sorted(received)}")
        waited = time.monotonic() - subscribed
        if slice_name:
            cloud = store.deserialize_cdr(received[CLOUD][0], CLOUD)
            raw = bytes(cloud.data.tobytes())
            points = [struct.unpack_from("<ffff", raw, i * cloud.point_step) for i in range(cloud.width)]
            finite = [p for p in points if p[3] != float("inf")]
            beyond = [p for p in points if p[3] == float("inf")]
            sample = [list(p) for p in finite[:: max(1, len(finite) // 5)][:5]] + [list(p[:3]) + [None] for p in beyond[:1]]
            print(json.dumps({"slice": {
                "points": cloud.width, "fields": [(f.name, f.offset, f.datatype) for f in cloud.fields],
                "finite": len(finite), "sample": sample}, "waited_s": time.monotonic() - subscribed}), flush=True)
            time.sleep(hold)
            return
        if grid:
            message = store.deserialize_cdr(received[GRID][0], GRID)
            values = [int(v) for v in message.data]
            origin = message.info.origin.position
            print(json.dumps({"grid": {
                "width": message.info.width, "height": message.info.height,
                "resolution": float(message.info.resolution), "origin": [origin.x, origin.y, origin.z],
                "frame_id": message.header.frame_id,
                "counts": {str(v): values.count(v) for v in sorted(set(values))}}, "waited_s": waited}), flush=True)
            time.sleep(hold)
            return
        octomap_bytes, octomap_attachment = received[OCTOMAP]
        cloud_bytes, _ = received[CLOUD]
        octomap = store.deserialize_cdr(octomap_bytes, OCTOMAP)
        cloud = store.deserialize_cdr(cloud_bytes, CLOUD)
        data = bytes(octomap.data.astype("uint8").tobytes())
        with open(out, "wb") as f:
            f.write(f"# Octomap OcTree binary file\nid {octomap.id}\nsize {count_nodes(data)}\n"
                    f"res {octomap.resolution}\ndata\n".encode())
            f.write(data)
        points = bytes(cloud.data.tobytes())
        fields = [(f.name, f.offset, f.datatype) for f in cloud.fields]
        probability = [struct.unpack_from("<f", points, i * cloud.point_step + 12)[0] for i in range(cloud.width)]
        sequence, stamp, length = struct.unpack_from("<qqB", octomap_attachment) if len(octomap_attachment) == 33 else (0, 0, 0)
        print(json.dumps({
            "octomap": {"id": octomap.id, "binary": bool(octomap.binary), "resolution": octomap.resolution,
                        "frame_id": octomap.header.frame_id, "bytes": len(data),
                        "attachment": {"sequence": sequence, "gid_length": length}},
            "cloud": {"points": cloud.width, "point_step": cloud.point_step, "fields": fields,
                      "probability_min": min(probability) if probability else None},
            "stamp": {"sec": octomap.header.stamp.sec, "nanosec": octomap.header.stamp.nanosec},
            "waited_s": waited,
        }), flush=True)
        time.sleep(hold)
        del tokens, subscribers


if __name__ == "__main__":
    main()
