"""A Zenoh peer in Python (eclipse-zenoh) asking a seamap server over Zenoh: the map's
statistics and the occupancy at points, with message types generated from proto/.

Usage: zenoh_query.py ENDPOINT SESSION x,y,z [x,y,z ...]
Logs in as SEAMAP_ZENOH_USER with SEAMAP_ZENOH_PASSWORD when they are set, and trusts
the CAs in SEAMAP_CA for a tls/ endpoint.
Prints JSON: {"map_version": V, "occupied": N, "probability": [...], "state": [...]}.
"""
import json
import sys
import tempfile
import time

import zenoh

from grpc_client import generate_stubs
from rmw_zenoh_node import peer_config


def ask(session, key, payload):
    for reply in session.get(key, payload=payload, timeout=10.0):
        if reply.ok is None:
            sys.exit(f"{key}: {reply.err.payload.to_bytes().decode()}")
        return reply.ok.payload.to_bytes()
    sys.exit(f"{key}: no reply")


def main():
    endpoint, session_id, *points = sys.argv[1:]
    with tempfile.TemporaryDirectory() as out_dir:
        generate_stubs(out_dir)
        from seamap.v1 import map_pb2

        with zenoh.open(peer_config(endpoint)) as z:
            time.sleep(0.5)  # let the peers exchange their declarations
            prefix = f"seamap/{session_id}/map"
            stats = map_pb2.MapStatistics.FromString(ask(z, f"{prefix}/statistics", b""))
            xyz = [float(v) for p in points for v in p.split(",")]
            request = map_pb2.OccupancyRequest(xyz_m=xyz)
            answer = map_pb2.OccupancyResponse.FromString(ask(z, f"{prefix}/occupancy", request.SerializeToString()))
            print(json.dumps({
                "map_version": stats.map_version,
                "occupied": stats.occupied,
                "probability": list(answer.voxels.probability),
                "state": [map_pb2.VoxelState.Name(s) for s in answer.voxels.state],
            }))


if __name__ == "__main__":
    main()
