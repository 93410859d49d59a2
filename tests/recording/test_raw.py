"""Raw messages: every layout streams them with their types, ``decode`` matches
``messages``, and the bytes readers agree with rosbags or decline."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from paad_data.errors import RecordingError
from paad_data.recording import header_stamp_ns, open_recording
from paad_data.recording.base import RawMessage
from paad_data.recording.raw import (
    raw_compressed_image_data,
    raw_header_stamp_ns,
    raw_laser_scan,
    raw_pose_array_xy,
)
from tests.recording import writers as w

ROS1 = get_typestore(Stores.ROS1_NOETIC)
ROS2 = get_typestore(Stores.LATEST)
SCAN_T = "sensor_msgs/msg/LaserScan"
POSES_T = "geometry_msgs/msg/PoseArray"
IMAGE_T = "sensor_msgs/msg/CompressedImage"


@pytest.mark.parametrize("layout", w.LAYOUTS)
def test_raw_messages_decode_to_what_messages_gives(tmp_path: Path, layout: str) -> None:
    path, items = w.write_layout(layout, tmp_path)
    with open_recording(path) as rec:
        topics = list(rec.info.topics)
        decoded = [(m.topic, m.log_time_ns, header_stamp_ns(m.msg))
                   for m in rec.messages(topics)]
        raws = list(rec.raw_messages(topics))
        again = [(r.topic, r.log_time_ns, header_stamp_ns(rec.decode(r))) for r in raws]
    assert again == decoded
    assert len(raws) == len(items)
    for raw in raws:
        assert raw.msgtype == w.TOPICS[raw.topic]
        assert raw.encoding == ("ros1" if "ros1" in layout else "cdr")
        assert raw.header  # every test topic starts with std_msgs/Header
    assert [raw_header_stamp_ns(r) for r in raws] == [d[2] for d in decoded]


def test_decode_raises_before_the_first_success_then_counts(tmp_path: Path) -> None:
    path, _ = w.write_layout("ros1", tmp_path)
    with open_recording(path) as rec:
        raws = list(rec.raw_messages([w.SCAN]))
        bad = raws[0]._replace(data=bytes(raws[0].data)[:-5])
        with pytest.raises(RecordingError, match="check its definition"):
            rec.decode(bad)
        assert rec.decode(raws[1]) is not None
        assert rec.decode(bad) is None
        assert rec.decode(bad) is None
        assert "undecodable: skipped 2 damaged messages on /scan" in rec.info.warnings


def _header(store: Any, ros1: bool, sec: int, nsec: int, frame: str) -> Any:
    t = store.types
    stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    return t["std_msgs/msg/Header"](**({"seq": 3} if ros1 else {}), stamp=stamp,
                                    frame_id=frame)


def _serialize(store: Any, msg: Any, msgtype: str, enc: str) -> bytes:
    if enc == "ros1":
        return bytes(store.serialize_ros1(msg, msgtype))
    return bytes(store.serialize_cdr(msg, msgtype, little_endian=enc == "cdr-le"))


def _raw(data: bytes, msgtype: str, enc: str) -> RawMessage:
    return RawMessage("/t", 0, data, msgtype, "ros1" if enc == "ros1" else "cdr", True)


def _deserialize(store: Any, data: bytes, msgtype: str, enc: str) -> Any:
    try:
        if enc == "ros1":
            return store.deserialize_ros1(data, msgtype)
        return store.deserialize_cdr(data, msgtype)
    except Exception:  # damaged: the bytes readers must decline these
        return None


ENCODINGS = st.sampled_from(["ros1", "cdr-le", "cdr-be"])
FRAMES = st.text(max_size=12)
FLOATS = st.floats(width=32, allow_nan=True, allow_infinity=True)
STAMPS = st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(0, 2**32 - 1))


def _damage(data: bytes, cut: int, flip: int | None) -> bytes:
    out = bytearray(data[: max(0, len(data) - cut)])
    if flip is not None and out:
        out[flip % len(out)] ^= 0xFF
    return bytes(out)


@settings(max_examples=150, deadline=None)
@given(enc=ENCODINGS, frame=FRAMES, stamp=STAMPS, fmt=st.text(max_size=6),
       payload=st.binary(max_size=40), cut=st.integers(0, 6),
       flip=st.none() | st.integers(0, 200))
def test_compressed_image_reader(enc: str, frame: str, stamp: tuple[int, int], fmt: str,
                                 payload: bytes, cut: int, flip: int | None) -> None:
    store = ROS1 if enc == "ros1" else ROS2
    msg = store.types[IMAGE_T](header=_header(store, enc == "ros1", *stamp, frame),
                               format=fmt, data=np.frombuffer(payload, np.uint8))
    data = _serialize(store, msg, IMAGE_T, enc)
    raw = _raw(data, IMAGE_T, enc)
    assert raw_header_stamp_ns(raw) == stamp[0] * 1_000_000_000 + stamp[1]
    view = raw_compressed_image_data(raw)
    assert view is not None
    assert bytes(view) == payload
    damaged = _damage(data, cut, flip)
    got = raw_compressed_image_data(_raw(damaged, IMAGE_T, enc))
    if got is not None:
        ref = _deserialize(store, damaged, IMAGE_T, enc)
        assert ref is not None
        assert bytes(got) == ref.data.tobytes()


@settings(max_examples=150, deadline=None)
@given(enc=ENCODINGS, frame=FRAMES, ranges=st.lists(FLOATS, max_size=20),
       n_int=st.integers(0, 4), range_max=FLOATS, cut=st.integers(0, 6),
       flip=st.none() | st.integers(0, 200))
def test_laser_scan_reader(enc: str, frame: str, ranges: list[float], n_int: int,
                           range_max: float, cut: int, flip: int | None) -> None:
    store = ROS1 if enc == "ros1" else ROS2
    msg = store.types[SCAN_T](
        header=_header(store, enc == "ros1", 5, 6, frame), angle_min=-1.0, angle_max=1.0,
        angle_increment=0.1, time_increment=0.0, scan_time=0.1, range_min=0.1,
        range_max=range_max, ranges=np.array(ranges, np.float32),
        intensities=np.ones(n_int, np.float32))
    data = _serialize(store, msg, SCAN_T, enc)
    for candidate in (data, _damage(data, cut, flip)):
        got = raw_laser_scan(_raw(candidate, SCAN_T, enc))
        ref = _deserialize(store, candidate, SCAN_T, enc)
        if candidate is data:
            assert got is not None
        if got is not None:
            assert ref is not None
            np.testing.assert_array_equal(got.ranges, ref.ranges)
            assert got.range_max == ref.range_max or (np.isnan(got.range_max)
                                                      and np.isnan(ref.range_max))


@settings(max_examples=150, deadline=None)
@given(enc=ENCODINGS, frame=FRAMES,
       poses=st.lists(st.tuples(st.floats(), st.floats()), max_size=12),
       cut=st.integers(0, 9), flip=st.none() | st.integers(0, 400))
def test_pose_array_reader(enc: str, frame: str, poses: list[tuple[float, float]], cut: int,
                           flip: int | None) -> None:
    store = ROS1 if enc == "ros1" else ROS2
    t = store.types
    items = [t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.5),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        for x, y in poses]
    msg = t[POSES_T](header=_header(store, enc == "ros1", 1, 2, frame), poses=items)
    data = _serialize(store, msg, POSES_T, enc)
    for candidate in (data, _damage(data, cut, flip)):
        got = raw_pose_array_xy(_raw(candidate, POSES_T, enc), 9)
        ref = _deserialize(store, candidate, POSES_T, enc)
        if candidate is data:
            assert got is not None
        if got is not None:
            assert ref is not None
            count, xy = got
            assert count == len(ref.poses)
            want = np.array([[p.position.x, p.position.y] for p in ref.poses[:9]],
                            np.float64).reshape(-1, 2)
            np.testing.assert_array_equal(xy, want)


def test_no_header_or_unknown_encoding_reads_nothing() -> None:
    data = bytes(16)
    assert raw_header_stamp_ns(RawMessage("/t", 0, data, SCAN_T, "ros1", False)) is None
    assert raw_header_stamp_ns(RawMessage("/t", 0, data, SCAN_T, "json", True)) is None
    assert raw_header_stamp_ns(RawMessage("/t", 0, b"\x00\x01", SCAN_T, "cdr", True)) is None
    assert raw_laser_scan(RawMessage("/t", 0, b"\x07\x01" + data, SCAN_T, "cdr", True)) is None
