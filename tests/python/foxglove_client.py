"""A Foxglove WebSocket client (protocol foxglove.websocket.v1), written from the
published spec with the `websockets` package, to check seamap's Foxglove server.

    foxglove_client.py observe ws://HOST:PORT SESSION [--token T] [--idle S] [--stall S]
                       [--until-eof]
        Subscribes to every channel of SESSION, decodes what comes until nothing new
        came for S seconds after the first scene (with --until-eof: and after standard
        input closed, so that a slow server's pauses do not end it), and prints a JSON
        summary: per topic
        the message count, and the newest message decoded (scene cubes, cloud points,
        transforms by child frame, image layout); the status messages; and what a bad
        subscribe and an unsupported op were answered. --stall S reads nothing for S
        seconds after subscribing (holding one message, as a client that falls behind).
    foxglove_client.py channels ws://HOST:PORT [--token T] [--no-subprotocol] [--ca PEM]
        Prints the advertised topics, or the HTTP status the upgrade was refused with
        (wss:// URLs trust the CA certificates in PEM).
Prints "ready" first (observe), once SESSION's channels are advertised.
"""

import argparse
import asyncio
import base64
import json
import ssl
import struct
import sys
import time

import websockets

SUBPROTOCOL = "foxglove.websocket.v1"


def url_of(args):
    return args.url + (f"/?access_token={args.token}" if args.token else "/")


async def first_messages(ws):
    """serverInfo, then the first advertise."""
    info = json.loads(await ws.recv())
    assert info["op"] == "serverInfo", info
    advertise = json.loads(await ws.recv())
    assert advertise["op"] == "advertise", advertise
    return info, advertise["channels"]


def decode(schema, message):
    if schema == "foxglove.SceneUpdate":
        cubes = [c for e in message["entities"] for c in e["cubes"]]
        return {
            "frame_id": message["entities"][0]["frame_id"],
            "cubes": [[c["pose"]["position"][k] for k in "xyz"] for c in cubes],
            "size": cubes[0]["size"]["x"] if cubes else None,
        }
    if schema == "foxglove.PointCloud":
        data = base64.b64decode(message["data"])
        stride = message["point_stride"]
        offsets = {f["name"]: f["offset"] for f in message["fields"]}
        assert all(f["type"] == 7 for f in message["fields"])  # FLOAT32
        points = []
        for k in range(0, len(data), stride):
            points.append([struct.unpack_from("<f", data, k + offsets[n])[0] for n in ("x", "y", "z", "probability")])
        return {"frame_id": message["frame_id"], "points": points}
    if schema == "foxglove.FrameTransform":
        return {
            "parent": message["parent_frame_id"],
            "child": message["child_frame_id"],
            "stamp": message["timestamp"]["sec"] + message["timestamp"]["nsec"] * 1e-9,
            "translation": [message["translation"][k] for k in "xyz"],
            "rotation": [message["rotation"][k] for k in "xyzw"],
        }
    if schema == "foxglove.RawImage":
        data = base64.b64decode(message["data"])
        return {
            "frame_id": message["frame_id"],
            "stamp": message["timestamp"]["sec"] + message["timestamp"]["nsec"] * 1e-9,
            "width": message["width"],
            "height": message["height"],
            "encoding": message["encoding"],
            "step": message["step"],
            "bytes": len(data),
        }
    raise ValueError(f"unexpected schema {schema}")


async def observe(args):
    queue = 1 if args.stall else 16
    async with websockets.connect(url_of(args), subprotocols=[SUBPROTOCOL], max_size=None, max_queue=queue) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        info, channels = await first_messages(ws)
        prefix = f"/{args.session}/"
        statuses = []
        # Channels come as the session and its vehicles appear.
        while not any(c["topic"] == prefix + "voxels" for c in channels) or not any(
            c["topic"].endswith("/sonar/vertical") and c["topic"].startswith(prefix) for c in channels
        ):
            message = json.loads(await ws.recv())
            if message["op"] == "advertise":
                channels += message["channels"]
        mine = {c["id"]: c for c in channels if c["topic"].startswith(prefix)}
        for c in mine.values():
            assert c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema", c
            json.loads(c["schema"])
        subscription_of = {sub: channel for sub, channel in enumerate(sorted(mine))}
        await ws.send(json.dumps({
            "op": "subscribe",
            "subscriptions": [{"id": sub, "channelId": ch} for sub, ch in subscription_of.items()],
        }))
        # What the server says to mistakes.
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 999, "channelId": 4_000_000}]}))
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 0, "channelId": sorted(mine)[0]}]}))
        await ws.send(json.dumps({"op": "getParameters", "parameterNames": []}))
        await ws.send(b"\x01\x00\x00\x00\x00{}")
        print("ready", flush=True)
        # With --until-eof, the caller closes our standard input once it has sent
        # everything; idle time counts only from then.
        finished_at = [None if args.until_eof else 0.0]
        if args.until_eof:
            async def wait_for_eof():
                await asyncio.get_running_loop().run_in_executor(None, sys.stdin.read)
                finished_at[0] = time.monotonic()
            eof_task = asyncio.ensure_future(wait_for_eof())  # referenced, so not collected
        await asyncio.sleep(args.stall)

        topics = {}
        first_scene = None
        last_new = time.monotonic()
        while True:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=0.5)
            except asyncio.TimeoutError:
                quiet_since = max(last_new, finished_at[0] or 0.0)
                if first_scene is not None and finished_at[0] is not None \
                        and time.monotonic() - quiet_since > args.idle:
                    break
                continue
            if isinstance(raw, str):
                message = json.loads(raw)
                if message["op"] == "status":
                    statuses.append({"level": message["level"], "message": message["message"]})
                continue
            opcode, sub, receive_ns = struct.unpack_from("<BIQ", raw, 0)
            assert opcode == 1, opcode
            channel = mine[subscription_of[sub]]
            decoded = decode(channel["schemaName"], json.loads(raw[13:]))
            entry = topics.setdefault(channel["topic"], {"schema": channel["schemaName"], "count": 0, "receive_ns": []})
            entry["count"] += 1
            entry["receive_ns"].append(receive_ns)
            if channel["schemaName"] == "foxglove.FrameTransform":
                entry.setdefault("by_child", {})[decoded["child"]] = decoded
            else:
                if channel["schemaName"] == "foxglove.SceneUpdate":
                    entry.setdefault("cube_counts", []).append(len(decoded["cubes"]))
                    first_scene = first_scene or time.monotonic()
                entry["last"] = decoded
            last_new = time.monotonic()
        for entry in topics.values():
            ns = entry.pop("receive_ns")
            entry["receive_span_s"] = (max(ns) - min(ns)) * 1e-9
        print(json.dumps({"server_info": info, "topics": topics, "statuses": statuses}))


async def list_channels(args):
    try:
        subprotocols = [] if args.no_subprotocol else [SUBPROTOCOL]
        tls = ssl.create_default_context(cafile=args.ca) if args.ca else None
        async with websockets.connect(url_of(args), subprotocols=subprotocols or None, ssl=tls) as ws:
            _, channels = await first_messages(ws)
            # Later advertises within a refresh period.
            try:
                while True:
                    message = json.loads(await asyncio.wait_for(ws.recv(), timeout=1.5))
                    if message["op"] == "advertise":
                        channels += message["channels"]
            except asyncio.TimeoutError:
                pass
            print(json.dumps({"topics": sorted(c["topic"] for c in channels)}))
    except websockets.exceptions.InvalidStatus as refused:
        body = refused.response.body.decode(errors="replace") if refused.response.body else ""
        print(json.dumps({"refused": refused.response.status_code, "body": body}))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("mode", choices=["observe", "channels"])
    parser.add_argument("url")
    parser.add_argument("session", nargs="?")
    parser.add_argument("--token")
    parser.add_argument("--idle", type=float, default=3.0)
    parser.add_argument("--stall", type=float, default=0.0)
    parser.add_argument("--until-eof", action="store_true")
    parser.add_argument("--no-subprotocol", action="store_true")
    parser.add_argument("--ca")
    args = parser.parse_args()
    asyncio.run(observe(args) if args.mode == "observe" else list_channels(args))


if __name__ == "__main__":
    sys.exit(main())
