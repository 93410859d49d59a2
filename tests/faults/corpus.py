"""Damaged recordings for the fault tests, made from synthetic ones with the real writers.

``rewrite_bag`` and ``rewrite_mcap`` copy a recording message by message through an
``edit`` function that may change, drop, duplicate or add messages, and write the result
with rosbags' ROS1 writer or the mcap writer. ``tiny_bag`` / ``tiny_mcap`` write a small
10 s recording of the four TerraSentia topics for the fuzz test.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import Writer as Writer1

from paad_data.synth.messages import MSGTYPES, TOPICS, typestore

S = 1_000_000_000
MS = 1_000_000
TOPICS_BY_ROLE = dict(TOPICS)
CAMERA, LIDAR, PLAN, MODE = (TOPICS[r] for r in ("camera", "lidar", "plan", "mode"))


class Item(NamedTuple):
    """One message of a recording being rewritten; ``index`` counts within its topic."""

    topic: str
    msgtype: str
    log_ns: int
    msg: Any
    index: int


Edit = Callable[[Item], Iterable[Item]]


def keep(item: Item) -> Iterable[Item]:
    return (item,)


def with_stamp(store: Any, msg: Any, stamp_ns: int) -> Any:
    """``msg`` with its header stamp set to ``stamp_ns``."""
    time = store.types["builtin_interfaces/msg/Time"](sec=stamp_ns // S, nanosec=stamp_ns % S)
    return dataclasses.replace(msg, header=dataclasses.replace(msg.header, stamp=time))


def stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * S + int(msg.header.stamp.nanosec)


def read_bag(src: Path) -> list[Item]:
    """Every message of a ROS1 bag, decoded, in receive order."""
    store = typestore(1)
    counts: dict[str, int] = {}
    items = []
    with Reader1(src) as reader:
        for conn, log_ns, raw in reader.messages():
            i = counts.get(conn.topic, 0)
            counts[conn.topic] = i + 1
            items.append(Item(conn.topic, conn.msgtype, log_ns,
                              store.deserialize_ros1(raw, conn.msgtype), i))
    return items


def write_bag(dst: Path, items: Iterable[Item], raw: dict[tuple[str, int], bytes] | None = None,
              topics: dict[str, str] | None = None, msgdefs: dict[str, str] | None = None
              ) -> Path:
    """A ROS1 bag of ``items`` (``raw`` replaces the bytes of (topic, index) messages);
    ``topics`` declares connections that may get no message; ``msgdefs`` replaces a
    topic's stored definition text (the messages stay serialised as the standard type)."""
    store = typestore(1)
    raw = raw or {}
    with Writer1(dst) as writer:
        conns: dict[str, Any] = {}

        def connect(topic: str, msgtype: str) -> None:
            text, md5 = store.generate_msgdef(msgtype)
            conns[topic] = writer.add_connection(
                topic, msgtype, msgdef=(msgdefs or {}).get(topic, text), md5sum=md5)

        for topic, msgtype in (topics or {}).items():
            connect(topic, msgtype)
        for item in items:
            if item.topic not in conns:
                connect(item.topic, item.msgtype)
            data = raw.get((item.topic, item.index))
            if data is None:
                data = store.serialize_ros1(item.msg, item.msgtype)
            writer.write(conns[item.topic], item.log_ns, data)
    return dst


def rewrite_bag(src: Path, dst: Path, edit: Edit = keep,
                raw: dict[tuple[str, int], bytes] | None = None,
                msgdefs: dict[str, str] | None = None) -> Path:
    """``src`` copied into a new bag through ``edit`` (messages re-sorted by receive time)."""
    out = [new for item in read_bag(src) for new in edit(item)]
    out.sort(key=lambda it: it.log_ns)
    return write_bag(dst, out, raw, msgdefs=msgdefs)


def rewrite_mcap(src: Path, dst: Path, schema_for: Callable[[str, Any], tuple[str, bytes]]
                 ) -> Path:
    """``src`` (an MCAP) copied with each channel's schema replaced by
    ``schema_for(topic, schema) -> (name, data)``; message bytes are unchanged."""
    with src.open("rb") as f_in, dst.open("wb") as f_out:
        reader = make_reader(f_in)
        header = reader.get_header()
        writer = McapWriter(f_out, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        writer.start(profile=header.profile, library="paad-data fault tests")
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages():
            if channel.id not in channels:
                name, data = schema_for(channel.topic, schema)
                sid = writer.register_schema(name=name, encoding=schema.encoding, data=data)
                channels[channel.id] = writer.register_channel(
                    topic=channel.topic, message_encoding=channel.message_encoding,
                    schema_id=sid)
            writer.add_message(channels[channel.id], log_time=message.log_time,
                               data=message.data, publish_time=message.publish_time)
        writer.finish()
    return dst


# -- tiny recordings for the fuzz test ----------------------------------------------------
TINY_RATES_HZ = {"camera": 10.0, "lidar": 10.0, "plan": 5.0, "mode": 2.0}
TINY_T0 = 1_650_000_000 * S


def tiny_messages(ros_version: int, duration_s: float = 10.0, n_beams: int = 1081
                  ) -> list[Item]:
    """The four topics at low rates, a 16 x 12 JPEG per frame, one disengagement at 6 s."""
    store = typestore(ros_version)
    t = store.types
    items = []
    for role, hz in TINY_RATES_HZ.items():
        step = round(S / hz)
        for i in range(int(duration_s * hz)):
            stamp = TINY_T0 + i * step + {"camera": 3, "lidar": 1, "plan": 5, "mode": 7}[role] * MS
            sec, nsec = divmod(stamp, S)
            time = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
            header = (t["std_msgs/msg/Header"](seq=i, stamp=time, frame_id="f")
                      if ros_version == 1 else t["std_msgs/msg/Header"](stamp=time, frame_id="f"))
            cls = t[MSGTYPES[role]]
            if role == "camera":
                img = np.full((12, 16, 3), 40 + 7 * (i % 20), np.uint8)
                _, buf = cv2.imencode(".jpg", img)
                msg = cls(header=header, format="jpeg", data=np.asarray(buf, np.uint8).ravel())
            elif role == "lidar":
                msg = cls(header=header, angle_min=-2.35, angle_max=2.35, angle_increment=0.0044,
                          time_increment=0.0, scan_time=0.1, range_min=0.05, range_max=30.0,
                          ranges=np.linspace(0.5, 5.0, n_beams, dtype=np.float32),
                          intensities=np.zeros(0, np.float32))
            elif role == "plan":
                poses = [t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=0.2 * (k + 1), y=0.01 * k, z=0.0),
                    orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
                    for k in range(9)]
                msg = cls(header=header, poses=poses)
            else:
                manual = 6.0 <= i / hz < 7.0
                msg = cls(header=header, datalog_switch=1, drive_mode=1 if manual else 2,
                          robot_controller_selection=0)
            items.append(Item(TOPICS[role], MSGTYPES[role], stamp + 2 * MS, msg, i))
    items.sort(key=lambda it: it.log_ns)
    return items


def tiny_bag(dst: Path) -> Path:
    return write_bag(dst, tiny_messages(1))


def tiny_mcap(dst: Path) -> Path:
    """A standalone ROS2-profile MCAP (CDR) of the tiny recording, several small chunks."""
    store = typestore(2)
    with dst.open("wb") as out:
        writer = McapWriter(out, chunk_size=16 << 10, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="paad-data fault tests")
        channels: dict[str, int] = {}
        for item in tiny_messages(2):
            if item.topic not in channels:
                text, _ = store.generate_msgdef(item.msgtype, ros_version=2)
                sid = writer.register_schema(name=item.msgtype, encoding="ros2msg",
                                             data=text.encode())
                channels[item.topic] = writer.register_channel(
                    topic=item.topic, message_encoding="cdr", schema_id=sid)
            writer.add_message(channels[item.topic], log_time=item.log_ns,
                               data=store.serialize_cdr(item.msg, item.msgtype),
                               publish_time=item.log_ns)
        writer.finish()
    return dst
