"""The synth tests' settings and a reader that decodes a recording of any format to
comparable content (imported by name: a `conftest` import depends on collection order)."""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader

from paad_data.synth import Knobs
from paad_data.synth.messages import typestore

SEED = 5
MINUTES = 0.4
DAY = 1
# Frequent failures, so that 24 s hold at least one disengagement and re-engagement; the
# draft camera keeps the session fast (full frames are checked in test_synth_truth.py).
KNOBS = Knobs(failure_every_s=6.0, weediness=0.9, draft_camera=True)


def raw_messages(path: Path) -> Iterator[tuple[str, str, int, Any]]:
    """(topic, msgtype, log_ns, decoded msg) of any synthetic recording, in file order.

    ROS1-profile MCAP files go through the mcap reader (rosbags' AnyReader refuses them)
    and rosbags' ROS1 deserialiser; every other format through AnyReader.
    """
    if path.suffix == ".mcap" and _mcap_profile(path) == "ros1":
        from mcap.reader import make_reader

        store = typestore(1)
        with path.open("rb") as f:
            for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
                assert schema is not None
                msgtype = schema.name.replace("/", "/msg/", 1)
                yield channel.topic, msgtype, message.log_time, store.deserialize_ros1(
                    message.data, msgtype)
        return
    with AnyReader([path]) as reader:
        for conn, log_ns, raw in reader.messages():
            yield conn.topic, conn.msgtype, log_ns, reader.deserialize(raw, conn.msgtype)


def _mcap_profile(path: Path) -> str:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        header = make_reader(f).get_header()
    return str(header.profile)


def stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def content(msg: Any, msgtype: str) -> bytes:
    """The format-free content of a message, as bytes to compare or hash."""
    if msgtype.endswith("CompressedImage"):
        body = msg.format.encode() + np.asarray(msg.data, dtype=np.uint8).tobytes()
    elif msgtype.endswith("LaserScan"):
        body = np.asarray(msg.ranges, dtype=np.float32).tobytes() + np.float32(
            [msg.angle_min, msg.angle_max, msg.angle_increment, msg.range_min, msg.range_max]
        ).tobytes()
    elif msgtype.endswith("PoseArray"):
        body = np.array([[p.position.x, p.position.y, p.orientation.z, p.orientation.w]
                         for p in msg.poses]).tobytes()
    else:
        body = bytes([msg.drive_mode & 0xFF, msg.datalog_switch & 0xFF])
    return stamp_ns(msg).to_bytes(8, "little") + msg.header.frame_id.encode() + body


def digest(path: Path) -> dict[str, str]:
    """Per topic: a hash over every message's log time and content."""
    hashes: dict[str, Any] = {}
    for topic, msgtype, log_ns, msg in raw_messages(path):
        h = hashes.setdefault(topic, hashlib.sha256())
        h.update(log_ns.to_bytes(8, "little"))
        h.update(content(msg, msgtype))
    return {topic: h.hexdigest() for topic, h in hashes.items()}
