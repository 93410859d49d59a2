"""Small recordings written with the real writers (rosbags, mcap), in every layout."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from paad_data.resources import packaged_msg_definitions

SCAN = "/scan"
PLAN = "/plan"
CAMERA = "/camera/image/compressed"
MODE = "/terrasentia/nav_mode"
T_LASER = "sensor_msgs/msg/LaserScan"
T_POSES = "geometry_msgs/msg/PoseArray"
T_IMAGE = "sensor_msgs/msg/CompressedImage"
T_TERRABOT = "fpn_msgs/msg/Terrabot"
TOPICS = {SCAN: T_LASER, PLAN: T_POSES, CAMERA: T_IMAGE, MODE: T_TERRABOT}
START_NS = 1_650_000_000_000_000_000
N_EACH = 6
LAYOUTS = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap-ros1", "mcap-ros2")


class Sample(NamedTuple):
    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


def typestore(ros1: bool, extra: dict[str, str] | None = None) -> Any:
    """rosbags' standard types plus the packaged Terrabot (and ``extra`` definitions)."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    defs = {T_TERRABOT: packaged_msg_definitions()[T_TERRABOT], **(extra or {})}
    for name, text in defs.items():
        store.register(get_types_from_msg(text, name))
    return store


def samples(store: Any, ros1: bool, n: int = N_EACH) -> list[Sample]:
    """``n`` messages per topic, interleaved in time, with distinct known contents."""
    t = store.types
    out: list[Sample] = []

    def header(i: int, stamp_ns: int, frame: str) -> Any:
        stamp = t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
        if ros1:
            return t["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id=frame)
        return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    for i in range(n):
        base = START_NS + i * 100_000_000
        ranges = (np.arange(1081, dtype=np.float32) * 0.01 + i).astype(np.float32)
        out.append(Sample(SCAN, T_LASER, base + 1, t[T_LASER](
            header=header(i, base, "laser"), angle_min=-2.35, angle_max=2.35,
            angle_increment=0.004363, time_increment=0.0, scan_time=0.025, range_min=0.05,
            range_max=30.0, ranges=ranges, intensities=np.zeros(0, dtype=np.float32))))
        poses = [t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=0.5 * k + i, y=0.1 * k, z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
            for k in range(9)]
        out.append(Sample(PLAN, T_POSES, base + 2, t[T_POSES](
            header=header(i, base - 5, "base_link"), poses=poses)))
        data = np.frombuffer(bytes([0xFF, 0xD8, i, 7, 9]) * 20, dtype=np.uint8)
        out.append(Sample(CAMERA, T_IMAGE, base + 3, t[T_IMAGE](
            header=header(i, base + 3_000_000, "camera"), format="jpeg", data=data)))
        out.append(Sample(MODE, T_TERRABOT, base + 4, t[T_TERRABOT](
            header=header(i, 0 if i == 0 else base, ""), datalog_switch=1,
            drive_mode=2 if i % 3 else 1, robot_controller_selection=i)))
    return out


def write_ros1(path: Path, items: list[Sample], store: Any, chunk_bytes: int = 4096) -> Path:
    writer = Writer1(path)
    writer.chunk_threshold = chunk_bytes  # several chunks, so a cut keeps some
    with writer:
        conns: dict[str, Any] = {}
        for s in items:
            if s.topic not in conns:
                conns[s.topic] = writer.add_connection(s.topic, s.msgtype, typestore=store)
            writer.write(conns[s.topic], s.log_time_ns, store.serialize_ros1(s.msg, s.msgtype))
    return path


def write_ros2(path: Path, items: list[Sample], store: Any, storage: str) -> Path:
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer2(path, version=9, storage_plugin=plugin) as writer:
        conns: dict[str, Any] = {}
        for s in items:
            if s.topic not in conns:
                conns[s.topic] = writer.add_connection(s.topic, s.msgtype, typestore=store)
            writer.write(conns[s.topic], s.log_time_ns, store.serialize_cdr(s.msg, s.msgtype))
    return path


def write_mcap(path: Path, items: list[Sample], store: Any, ros1: bool,
               profile: str | None = None, chunk_size: int = 1024,
               compression: CompressionType = CompressionType.ZSTD) -> Path:
    """A standalone MCAP: ros1 (ros1msg schemas, ros1 bytes) or ros2 (ros2msg, cdr)."""
    with path.open("wb") as out:
        writer = McapWriter(out, chunk_size=chunk_size, compression=compression)
        writer.start(profile=("ros1" if ros1 else "ros2") if profile is None else profile,
                     library="paad-data tests")
        channels: dict[str, int] = {}
        for s in items:
            if s.topic not in channels:
                text, _ = store.generate_msgdef(s.msgtype, ros_version=1 if ros1 else 2)
                name = s.msgtype.replace("/msg/", "/") if ros1 else s.msgtype
                schema = writer.register_schema(
                    name=name, encoding="ros1msg" if ros1 else "ros2msg", data=text.encode())
                channels[s.topic] = writer.register_channel(
                    topic=s.topic, message_encoding="ros1" if ros1 else "cdr", schema_id=schema)
            data = store.serialize_ros1(s.msg, s.msgtype) if ros1 else \
                store.serialize_cdr(s.msg, s.msgtype)
            writer.add_message(channel_id=channels[s.topic], log_time=s.log_time_ns,
                               data=bytes(data), publish_time=s.log_time_ns)
        writer.finish()
    return path


def write_layout(layout: str, folder: Path, n: int = N_EACH) -> tuple[Path, list[Sample]]:
    """One recording of the standard content in ``layout``; returns it and its samples."""
    ros1 = layout in ("ros1", "mcap-ros1")
    store = typestore(ros1)
    items = samples(store, ros1, n)
    writers: dict[str, Callable[[], Path]] = {
        "ros1": lambda: write_ros1(folder / "rec.bag", items, store),
        "ros2-sqlite3": lambda: write_ros2(folder / "rec_sqlite", items, store, "sqlite3"),
        "ros2-mcap": lambda: write_ros2(folder / "rec_mcap", items, store, "mcap"),
        "mcap-ros1": lambda: write_mcap(folder / "rec1.mcap", items, store, ros1=True),
        "mcap-ros2": lambda: write_mcap(folder / "rec2.mcap", items, store, ros1=False),
    }
    return writers[layout](), items
