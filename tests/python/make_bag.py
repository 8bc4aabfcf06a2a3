"""Converts a seamap recording (SMREC001, written by `seamap sim`) into a rosbag2 MCAP bag,
as a BlueROV2-class vehicle running ROS 2 would record it: with the Python `rosbags`
package's own CDR serializer and rosbag2 writer, so the bytes come from an implementation
that is not seamap's.

Topics (the binding in tests/ros2/binding.toml):
  /rov1/sonar_h/image     marine_acoustic_msgs/msg/ProjectedSonarImage, dtype UINT8
  /rov1/sonar_v/image     marine_acoustic_msgs/msg/ProjectedSonarImage, dtype FLOAT32
  /rov1/camera/image/compressed   sensor_msgs/msg/CompressedImage, jpeg
  /rov1/camera/mask       sensor_msgs/msg/Image, mono16 instance labels
  /rov1/odometry          nav_msgs/msg/Odometry (odom -> base_link)

Usage: make_bag.py RECORDING OUT.mcap [--compression none|zstd|lz4] [--big-endian] [--bad]
                   [--twin TWIN.smrec] [--tf-static SHIFT_M] [--direct-zstd]
       make_bag.py RECORDING OUT_DIR --sqlite3 PARTS
  --sqlite3      write a Humble-style rosbag2 directory instead: SQLite (.db3) storage,
                 metadata version 5, split into PARTS files listed in its metadata.yaml
                 (each written by rosbags' SQLite writer); rosbags' reader reads it back
  --compression  rewrite the bag's chunks with this compression (Python `mcap` writer)
  --direct-zstd  write the bag straight through the Python `mcap` writer with zstd chunks
                 (rosbags still serialises every message), reading RECORDING as it goes:
                 for long passes, where an uncompressed bag would not fit on the disk
                 (RECORDING may be a FIFO that `seamap sim --out` writes)
  --big-endian   serialise every message as big-endian CDR
  --bad          interleave refusable messages half-way: a truncated ping, a ping with an
                 unknown dtype, one whose beams and data disagree, a CompressedImage in
                 an unknown format, and /tf_static messages of the wrong type
  --tf-static    first publish /tf_static with the rig's sensor frames (base_link ->
                 sonar_h, sonar_v in the sonar message's frame, camera_optical), the
                 vertical sonar moved SHIFT_M metres forward (0 for the rig's own)
  --twin         also write the pass as a recording holding exactly what the bag can carry
                 (float32 ranges, nanosecond stamps, bearings as atan2(-y, z) of the beam
                 directions, JPEG images): a bag and its twin must map bit for bit alike
Prints JSON: {"messages": N, "topics": {topic: count}}.
"""
import io
import json
import math
import pathlib
import shutil
import struct
import sys
import tempfile

import numpy as np
import yaml
from PIL import Image as PilImage
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

HERE = pathlib.Path(__file__).resolve().parent
MSG_ROOT = HERE.parent / "ros2" / "msg"
sys.path.insert(0, str(HERE))
from grpc_client import generate_stubs  # noqa: E402

H, V, CAM, MASK, ODOM = (
    "/rov1/sonar_h/image",
    "/rov1/sonar_v/image",
    "/rov1/camera/image/compressed",
    "/rov1/camera/mask",
    "/rov1/odometry",
)
SONAR = "marine_acoustic_msgs/msg/ProjectedSonarImage"


def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(MSG_ROOT.glob("*/msg/*.msg")):
        name = f"{path.parts[-3]}/msg/{path.stem}"
        types.update(get_types_from_msg(path.read_text(), name))
    store.register(types)
    return store


def read_recording(path):
    """The recording's header and its sensor messages (an iterator, read as it goes: a long
    recording never has to fit in memory), parsed with protoc's Python stubs."""
    from seamap.v1 import ingest_pb2, recording_pb2

    f = open(path, "rb")
    assert f.read(8) == b"SMREC001", "not a seamap recording"

    def record():
        length, shift = 0, 0
        while True:
            byte = f.read(1)
            if not byte:
                return None
            length |= (byte[0] & 0x7F) << shift
            shift += 7
            if byte[0] < 0x80:
                break
        data = f.read(length)
        assert len(data) == length, "the recording is truncated"
        return data

    header = recording_pb2.RecordingHeader.FromString(record())

    def messages():
        with f:
            while (data := record()) is not None:
                yield ingest_pb2.SensorMessage.FromString(data)

    return header, messages()


class DirectMcap:
    """rosbags' Writer's `add_connection` and `write`, onto an MCAP file with zstd chunks
    (the ros2 profile, ros2msg schemas and cdr channels, as rosbag2 writes them)."""

    def __init__(self, path):
        from mcap.writer import CompressionType, Writer as McapWriter

        self.file = open(path, "wb")
        self.writer = McapWriter(self.file, compression=CompressionType.ZSTD, chunk_size=4 << 20)
        self.writer.start(profile="ros2", library="make_bag.py")

    def add_connection(self, topic, typename, typestore):
        text, _ = typestore.generate_msgdef(typename, ros_version=2)
        schema = self.writer.register_schema(typename, "ros2msg", text.encode())
        return self.writer.register_channel(topic, "cdr", schema)

    def write(self, channel, timestamp, data):
        self.writer.add_message(channel, log_time=timestamp, data=data, publish_time=timestamp)

    def __enter__(self):
        return self

    def __exit__(self, *_):
        self.writer.finish()
        self.file.close()


class SplitSqlite:
    """rosbags' Writer's `add_connection` and `write` onto a Humble-style rosbag2 bag
    (SQLite storage, metadata version 5) split into `parts` files, as `ros2 bag record
    --max-bag-size` leaves one: each part written by rosbags' own SQLite writer (its
    oldest, version 8), then gathered into one directory whose metadata.yaml lists them
    in order, with Humble's version and fields. `part` says which
    file the next messages go to."""

    def __init__(self, out, parts, tmp):
        self.out, self.parts, self.part = pathlib.Path(out), parts, 0
        self.writers = [Writer(pathlib.Path(tmp) / f"part{k}", version=8, storage_plugin=StoragePlugin.SQLITE3)
                        for k in range(parts)]
        self.connections = []

    def add_connection(self, topic, typename, typestore):
        self.connections.append([w.add_connection(topic, typename, typestore=typestore) for w in self.writers])
        return len(self.connections) - 1

    def write(self, channel, timestamp, data):
        self.writers[self.part].write(self.connections[channel][self.part], timestamp, data)

    def __enter__(self):
        for w in self.writers:
            w.open()
        return self

    def __exit__(self, *_):
        for w in self.writers:
            w.close()
        self.out.mkdir(parents=True, exist_ok=True)
        merged, files, counts = None, [], {}
        for k, w in enumerate(self.writers):
            (db3,) = w.path.glob("*.db3")
            name = f"{self.out.name}_{k}.db3"
            shutil.move(db3, self.out / name)
            info = yaml.safe_load((w.path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            for f in info["files"]:
                files.append({**f, "path": name})
            for t in info["topics_with_message_count"]:
                key = t["topic_metadata"]["name"]
                if key in counts:
                    counts[key]["message_count"] += t["message_count"]
                else:
                    counts[key] = t
            if merged is None:
                merged = info
            else:
                start = min(merged["starting_time"]["nanoseconds_since_epoch"],
                            info["starting_time"]["nanoseconds_since_epoch"])
                end = max(merged["starting_time"]["nanoseconds_since_epoch"] + merged["duration"]["nanoseconds"],
                          info["starting_time"]["nanoseconds_since_epoch"] + info["duration"]["nanoseconds"])
                merged["starting_time"]["nanoseconds_since_epoch"] = start
                merged["duration"]["nanoseconds"] = end - start
                merged["message_count"] += info["message_count"]
        # Humble's rosbag2 writes metadata version 5: without what later versions added.
        merged["version"] = 5
        for later in ("ros_distro", "custom_data"):
            merged.pop(later, None)
        for t in counts.values():
            t["topic_metadata"].pop("type_description_hash", None)
        merged["relative_file_paths"] = [f["path"] for f in files]
        merged["files"] = files
        merged["topics_with_message_count"] = list(counts.values())
        (self.out / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": merged}))


class Bag:
    def __init__(self, store, writer, big_endian, twin):
        self.store, self.writer, self.little = store, writer, not big_endian
        self.connections, self.counts = {}, {}
        self.twin = [] if twin else None  # SensorMessages as the bag carries them

    def keep(self, message):
        if self.twin is not None:
            self.twin.append(message)

    def seconds(self, stamp):
        """The stamp as a ROS Time carries it, in seconds as seamap reads it back."""
        t = self.time(stamp)
        return float(t.sec) + float(t.nanosec) * 1e-9

    def time(self, stamp):
        sec = math.floor(stamp)
        nanosec = round((stamp - sec) * 1e9)
        if nanosec >= 1_000_000_000:
            sec, nanosec = sec + 1, nanosec - 1_000_000_000
        return self.store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)

    def header(self, stamp, frame):
        return self.store.types["std_msgs/msg/Header"](stamp=self.time(stamp), frame_id=frame)

    def write(self, topic, typename, message, stamp, raw=None):
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, typename, typestore=self.store)
        t = self.time(stamp)
        data = raw if raw is not None else self.store.serialize_cdr(message, typename, little_endian=self.little)
        self.writer.write(self.connections[topic], t.sec * 1_000_000_000 + t.nanosec, bytes(data))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def ping(self, p, stamp_override=None, dtype=None, beam_count=None):
        T = self.store.types
        vertical = p.role == 2  # SONAR_ROLE_VERTICAL
        beams = [T["geometry_msgs/msg/Vector3"](x=0.0, y=-math.sin(b), z=math.cos(b)) for b in p.bearings_rad]
        if p.HasField("uniform"):
            ranges = [p.uniform.start_m + i * p.uniform.resolution_m for i in range(p.range_count)]
        else:
            ranges = list(p.explicit.ranges_m)
        samples = np.frombuffer(p.u8, dtype=np.uint8)
        if vertical:
            data, code = samples.astype("<f4" if self.little else ">f4").tobytes(), 8
        else:
            data, code = samples.tobytes(), 0
        message = T[SONAR](
            header=self.header(p.stamp_s if stamp_override is None else stamp_override,
                               "sonar_v" if vertical else "sonar_h"),
            ping_info=T["marine_acoustic_msgs/msg/PingInfo"](
                frequency=1.2e6 if vertical else 7.5e5, sound_speed=1500.0,
                tx_beamwidths=np.array([], dtype=np.float32), rx_beamwidths=np.array([], dtype=np.float32)),
            beam_directions=beams,
            ranges=np.array(ranges, dtype=np.float32),
            image=T["marine_acoustic_msgs/msg/SonarImageData"](
                is_bigendian=not self.little, dtype=code if dtype is None else dtype,
                beam_count=p.beam_count if beam_count is None else beam_count,
                data=np.frombuffer(data, dtype=np.uint8)),
        )
        if stamp_override is None:
            from seamap.v1 import ingest_pb2, sensors_pb2

            twin = sensors_pb2.SonarPing(
                stamp_s=self.seconds(p.stamp_s), role=p.role, range_count=len(ranges), beam_count=len(beams),
                bearings_rad=[math.atan2(-b.y, b.z) for b in beams],
                explicit=sensors_pb2.ExplicitRanges(ranges_m=[float(r) for r in np.array(ranges, dtype=np.float32)]))
            if vertical:
                twin.f32.values.extend(float(v) for v in samples.astype(np.float32))
            else:
                twin.u8 = samples.tobytes()
            self.keep(ingest_pb2.SensorMessage(vehicle_id="rov1", sonar_ping=twin))
        return (V if vertical else H), message

    def camera(self, f):
        from seamap.v1 import ingest_pb2, sensors_pb2

        T = self.store.types
        header = self.header(f.stamp_s, "camera_optical")
        twin = sensors_pb2.CameraFrame(stamp_s=self.seconds(f.stamp_s))
        if f.HasField("image"):
            assert f.image.encoding == 2, "recordings carry PNG images"
            out = io.BytesIO()
            PilImage.open(io.BytesIO(f.image.data)).convert("RGB").save(out, format="JPEG", quality=90)
            image = T["sensor_msgs/msg/CompressedImage"](
                header=header, format="jpeg", data=np.frombuffer(out.getvalue(), dtype=np.uint8))
            self.write(CAM, "sensor_msgs/msg/CompressedImage", image, f.stamp_s)
            twin.image.CopyFrom(sensors_pb2.Image(
                width=f.image.width, height=f.image.height, encoding=3, data=out.getvalue()))
        if f.HasField("mask"):
            w, h = f.mask.width, f.mask.height
            labels = np.frombuffer(f.mask.labels_u16_le, dtype="<u2")
            data = labels.astype("<u2" if self.little else ">u2").tobytes()
            mask = T["sensor_msgs/msg/Image"](
                header=header, height=h, width=w, encoding="mono16", is_bigendian=int(not self.little),
                step=2 * w, data=np.frombuffer(data, dtype=np.uint8))
            self.write(MASK, "sensor_msgs/msg/Image", mask, f.stamp_s)
            twin.mask.CopyFrom(f.mask)
        self.keep(ingest_pb2.SensorMessage(vehicle_id="rov1", camera_frame=twin))

    def pose(self, p):
        T = self.store.types
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=p.x, y=p.y, z=p.z),
            orientation=T["geometry_msgs/msg/Quaternion"](x=p.qx, y=p.qy, z=p.qz, w=p.qw))
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        odometry = T["nav_msgs/msg/Odometry"](
            header=self.header(p.stamp_s, "odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=np.zeros(36)))
        self.write(ODOM, "nav_msgs/msg/Odometry", odometry, p.stamp_s)
        from seamap.v1 import ingest_pb2, sensors_pb2

        twin = sensors_pb2.Pose()
        twin.CopyFrom(p)
        twin.stamp_s = self.seconds(p.stamp_s)
        self.keep(ingest_pb2.SensorMessage(vehicle_id="rov1", pose=twin))

    def bad(self, ping, stamp):
        """Messages seamap must refuse, each naming its topic, type and field."""
        topic, m = self.ping(ping, stamp_override=stamp)
        good = self.store.serialize_cdr(m, SONAR, little_endian=self.little)
        self.write(topic, SONAR, None, stamp, raw=bytes(good)[: len(good) // 2])  # truncated
        topic, m = self.ping(ping, stamp_override=stamp, dtype=12)  # no such dtype
        self.write(topic, SONAR, m, stamp)
        topic, m = self.ping(ping, stamp_override=stamp, beam_count=ping.beam_count + 1)  # beams ≠ data
        self.write(topic, SONAR, m, stamp)
        T = self.store.types
        tiff = T["sensor_msgs/msg/CompressedImage"](
            header=self.header(stamp, "camera_optical"), format="tiff", data=np.zeros(16, dtype=np.uint8))
        self.write(CAM, "sensor_msgs/msg/CompressedImage", tiff, stamp)
        text = T["std_msgs/msg/String"](data="not a transform")
        self.write("/tf_static", "std_msgs/msg/String", text, stamp)


def rotation(rpy_deg):
    r, p, y = (math.radians(a) for a in rpy_deg)
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def quaternion(m):
    """(x, y, z, w) of a rotation matrix."""
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return x, y, z, w


# seamap's sonar axes in the sonar message's frame (z forward, x up): x_s = z, y_s = -y, z_s = x.
SONAR_MESSAGE_FRAME = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]], dtype=float)


def tf_static(bag, rig_toml, shift, stamp):
    import tomllib

    rig = tomllib.loads(rig_toml)
    T = bag.store.types
    transforms = []
    for section, frame, sonar in [("horizontal_sonar", "sonar_h", True), ("vertical_sonar", "sonar_v", True),
                                  ("camera", "camera_optical", False)]:
        if section not in rig:
            continue
        xyz = list(rig[section]["xyz"])
        if section == "vertical_sonar":
            xyz[0] += shift
        m = rotation(rig[section]["rpy_deg"])
        if sonar:
            m = m @ SONAR_MESSAGE_FRAME.T  # T_base_message = T_base_seamap · T_seamap_message
        x, y, z, w = quaternion(m)
        transforms.append(T["geometry_msgs/msg/TransformStamped"](
            header=bag.header(stamp, "base_link"), child_frame_id=frame,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))))
    bag.write("/tf_static", "tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=transforms), stamp)


def varint(n):
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


def write_recording(path, header, messages):
    with open(path, "wb") as out:
        out.write(b"SMREC001")
        for m in [header, *messages]:
            data = m.SerializeToString()
            out.write(varint(len(data)) + data)


def rechunk(source, target, compression):
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer as McapWriter

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    with open(source, "rb") as f, open(target, "wb") as out:
        reader = make_reader(f)
        writer = McapWriter(out, compression=kind, chunk_size=256 * 1024)
        writer.start(profile="ros2", library="make_bag.py")
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time,
                               message.sequence)
        writer.finish()


def main():
    args = sys.argv[1:]
    recording, out = args[0], pathlib.Path(args[1])
    compression = args[args.index("--compression") + 1] if "--compression" in args else None
    with tempfile.TemporaryDirectory() as tmp:
        generate_stubs(tmp)
        header, messages = read_recording(recording)
        if "--bad" in args or "--tf-static" in args:
            messages = list(messages)  # these look ahead
        store = typestore()
        bag_dir = pathlib.Path(tmp) / "bag"
        direct = "--direct-zstd" in args
        parts = int(args[args.index("--sqlite3") + 1]) if "--sqlite3" in args else 0
        if parts:
            messages = list(messages)  # split by position
        if direct:
            out.parent.mkdir(parents=True, exist_ok=True)
        if parts:
            writer_of = SplitSqlite(out, parts, tmp)
        elif direct:
            writer_of = DirectMcap(out)
        else:
            writer_of = Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        with writer_of as writer:
            bag = Bag(store, writer, "--big-endian" in args, "--twin" in args)
            if "--bad" in args:
                first_ping = next(m.sonar_ping for m in messages if m.HasField("sonar_ping"))
            if "--tf-static" in args:
                first_stamp = min(getattr(m, m.WhichOneof("payload")).stamp_s for m in messages[:10])
                tf_static(bag, header.rig_toml, float(args[args.index("--tf-static") + 1]), first_stamp)
            for k, m in enumerate(messages):
                if parts:
                    writer.part = k * parts // len(messages)
                if "--bad" in args and k == len(messages) // 2:
                    bag.bad(first_ping, stamp=m.sonar_ping.stamp_s if m.HasField("sonar_ping") else 0.0)
                kind = m.WhichOneof("payload")
                if kind == "sonar_ping":
                    topic, ping = bag.ping(m.sonar_ping)
                    bag.write(topic, SONAR, ping, m.sonar_ping.stamp_s)
                elif kind == "camera_frame":
                    bag.camera(m.camera_frame)
                elif kind == "pose":
                    bag.pose(m.pose)
        if parts:
            from rosbags.highlevel import AnyReader
            with AnyReader([out]) as reader:  # rosbags reads the split bag back
                assert reader.message_count == sum(bag.counts.values()), reader.message_count
        if direct or parts:
            print(json.dumps({"messages": sum(bag.counts.values()), "topics": bag.counts,
                              "vehicle": header.vehicle_id}))
            return
        (mcap_file,) = bag_dir.glob("*.mcap")
        out.parent.mkdir(parents=True, exist_ok=True)
        if "--twin" in args:
            write_recording(args[args.index("--twin") + 1], header, bag.twin)
        if compression:
            rechunk(mcap_file, out, compression)
        else:
            shutil.move(mcap_file, out)
    print(json.dumps({"messages": sum(bag.counts.values()), "topics": bag.counts, "vehicle": header.vehicle_id}))


if __name__ == "__main__":
    main()
