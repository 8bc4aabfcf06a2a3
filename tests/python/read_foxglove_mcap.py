"""Reads a seamap MCAP export with the `mcap` package, as Foxglove would open it.

Usage: read_foxglove_mcap.py FILE.mcap
Prints JSON: {"channels": {topic: [schema name, schema encoding, message encoding]},
"messages": {topic: count}, "cubes": N, "cube_edge": m, "cloud_points": N,
"cloud_fields": [names], "tf_children": {child frame: count}}.
"""
import base64
import json
import sys

from mcap.reader import make_reader


def main():
    channels, messages, tf_children = {}, {}, {}
    cubes = cloud_points = edge = None
    fields = []
    with open(sys.argv[1], "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            channels[channel.topic] = [schema.name, schema.encoding, channel.message_encoding]
            messages[channel.topic] = messages.get(channel.topic, 0) + 1
            body = json.loads(message.data)
            if schema.name == "foxglove.SceneUpdate":
                entity = body["entities"][0]
                cubes = len(entity["cubes"])
                edge = entity["cubes"][0]["size"]["x"] if entity["cubes"] else None
            elif schema.name == "foxglove.PointCloud":
                data = base64.b64decode(body["data"])
                cloud_points = len(data) // body["point_stride"]
                fields = [field["name"] for field in body["fields"]]
            elif schema.name == "foxglove.FrameTransform":
                child = body["child_frame_id"]
                tf_children[child] = tf_children.get(child, 0) + 1
    print(json.dumps({"channels": channels, "messages": messages, "cubes": cubes, "cube_edge": edge,
                      "cloud_points": cloud_points, "cloud_fields": fields, "tf_children": tf_children}))


if __name__ == "__main__":
    main()
