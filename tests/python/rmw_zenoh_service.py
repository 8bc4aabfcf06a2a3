"""A ROS 2 service client on rmw_zenoh, in Python with eclipse-zenoh and nothing of
seamap's, calling a session's `octomap_msgs/srv/GetOctomap` service as rclcpp's client
would through rmw_zenoh: it waits for the server's liveliness token (`SS`, as
`wait_for_service` does), declares its own (`SC`), and sends a query on
`<domain>/<service>/<dds type>/<RIHS01 hash>` with target ALL_COMPLETE, no consolidation,
the empty request in CDR (`00 01 00 00 00`) and rmw_zenoh's 33-byte attachment (sequence
number, timestamp, client GID). The reply must echo the sequence number and GID; its
payload is the response in CDR (`octomap_msgs/msg/Octomap map`), decoded with `rosbags`
and written as a .bt file OctoMap's tools load.

The hash is the one ROS 2 Jazzy's rosidl_generator_type_description computes for
octomap_msgs' GetOctomap (REP 2011: request, response and event described together).

Usage: rmw_zenoh_service.py ENDPOINT SERVICE OUT.bt [DOMAIN] [--no-attachment]
Prints JSON: {"reply": {"sequence": N, "gid_echoed": bool}, "octomap": {...}} or, for an
error reply, {"error": "..."}.
"""
import json
import os
import struct
import sys
import time

import zenoh

from make_bag import typestore
from rmw_zenoh_map import count_nodes
from rmw_zenoh_node import QOS, dds, mangle, peer_config

GET_OCTOMAP = "octomap_msgs/srv/GetOctomap"
HASHES = {GET_OCTOMAP: "RIHS01_c43f2ceb835f797f3d2a2c3d9000e4691207d8c7bfb443119b4e90daaabb5d6c"}


def main():
    args = sys.argv[1:]
    with_attachment = "--no-attachment" not in args
    args = [a for a in args if a != "--no-attachment"]
    endpoint, service, out = args[0], args[1], args[2]
    domain = int(args[3]) if len(args) > 3 else 0
    store = typestore()
    rihs = HASHES[GET_OCTOMAP]
    key = f"{domain}/{service.strip('/')}/{dds(GET_OCTOMAP)}/{rihs}"
    with zenoh.open(peer_config(endpoint)) as z:
        zid = str(z.info.zid())
        token = f"@ros2_lv/{domain}/{zid}/0/1/SC/%/%/saver/{mangle(service)}/{dds(GET_OCTOMAP)}/{rihs}/{QOS}"
        tokens = [z.liveliness().declare_token(f"@ros2_lv/{domain}/{zid}/0/0/NN/%/%/saver"),
                  z.liveliness().declare_token(token)]
        deadline = time.time() + 20
        while time.time() < deadline:
            servers = [r for r in z.liveliness().get(f"@ros2_lv/{domain}/*/*/*/SS/*/*/*/{mangle(service)}/**",
                                                     timeout=2.0) if r.ok is not None]
            if servers:
                break
            time.sleep(0.2)
        else:
            sys.exit(f"no server of {service} within 20 s")
        gid = os.urandom(16)
        sequence = 1
        attachment = struct.pack("<qqB", sequence, time.time_ns(), 16) + gid if with_attachment else None
        replies = z.get(key, target=zenoh.QueryTarget.ALL_COMPLETE, consolidation=zenoh.ConsolidationMode.NONE,
                        payload=b"\x00\x01\x00\x00\x00", attachment=attachment, timeout=20.0)
        for reply in replies:
            if reply.ok is None:
                print(json.dumps({"error": reply.err.payload.to_string()}))
                return
            sample = reply.ok
            back = sample.attachment.to_bytes() if sample.attachment is not None else b""
            got_sequence, _, length = struct.unpack_from("<qqB", back)
            octomap = store.deserialize_cdr(sample.payload.to_bytes(), "octomap_msgs/msg/Octomap")
            data = bytes(octomap.data.astype("uint8").tobytes())
            with open(out, "wb") as f:
                f.write(f"# Octomap OcTree binary file\nid {octomap.id}\nsize {count_nodes(data)}\n"
                        f"res {octomap.resolution}\ndata\n".encode())
                f.write(data)
            print(json.dumps({
                "reply": {"sequence": got_sequence, "gid_echoed": length == 16 and back[17:33] == gid},
                "octomap": {"id": octomap.id, "binary": bool(octomap.binary), "resolution": octomap.resolution,
                            "frame_id": octomap.header.frame_id, "bytes": len(data),
                            "stamp": {"sec": octomap.header.stamp.sec, "nanosec": octomap.header.stamp.nanosec}},
            }))
            return
        sys.exit(f"no reply ({len(tokens)} tokens held)")


if __name__ == "__main__":
    main()
