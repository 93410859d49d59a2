"""Every format opens with the libraries third-party tools use, with the REFERENCE topics,
types, rates and message contents."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from synth_support import MINUTES, raw_messages, stamp_ns

from paad_data.synth import FORMATS, MSGTYPES, RATES_HZ, TOPICS

ROLE_OF = {topic: role for role, topic in TOPICS.items()}
DURATION_S = MINUTES * 60


def _expected(role: str) -> float:
    return RATES_HZ[role] * DURATION_S


@pytest.mark.parametrize("fmt", [f for f in FORMATS if f != "mcap"])
def test_anyreader_opens_with_topics_types_counts(recordings: dict[str, Path], fmt: str) -> None:
    with AnyReader([recordings[fmt]]) as reader:
        found = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    assert set(found) == set(TOPICS.values())
    for topic, (msgtype, count) in found.items():
        role = ROLE_OF[topic]
        assert msgtype == MSGTYPES[role]
        assert abs(count - _expected(role)) <= 0.01 * _expected(role), (topic, count)


def test_ros1_mcap_is_refused_by_anyreader_but_has_ros1_schemas(
    recordings: dict[str, Path],
) -> None:
    from mcap.reader import make_reader

    with recordings["mcap"].open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros1"
        summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    schemas = {s.id: s for s in summary.schemas.values()}
    for cid, channel in summary.channels.items():
        role = ROLE_OF[channel.topic]
        schema = schemas[channel.schema_id]
        assert channel.message_encoding == "ros1"
        assert schema.encoding == "ros1msg"
        assert schema.name == MSGTYPES[role].replace("/msg/", "/")
        count = summary.statistics.channel_message_counts[cid]
        assert abs(count - _expected(role)) <= 0.01 * _expected(role)


@pytest.mark.parametrize(("fmt", "profile"), [("mcap", "ros1"), ("mcap-cdr", "ros2")])
def test_mcap_files_decode_with_the_matching_mcap_decoder(
    recordings: dict[str, Path], fmt: str, profile: str
) -> None:
    from mcap.reader import make_reader

    if profile == "ros1":
        from mcap_ros1.decoder import DecoderFactory
    else:
        from mcap_ros2.decoder import DecoderFactory  # type: ignore[no-redef]
    seen: dict[str, object] = {}
    with recordings[fmt].open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == profile
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            seen.setdefault(ROLE_OF[channel.topic], msg)
            if len(seen) == 4:
                break
    assert seen["camera"].format == "jpeg"  # type: ignore[attr-defined]
    assert len(seen["lidar"].ranges) == 1081  # type: ignore[attr-defined]
    assert len(seen["plan"].poses) == 19  # type: ignore[attr-defined]
    assert seen["mode"].drive_mode == 2  # type: ignore[attr-defined]


def test_ros1_bag_connection_headers_carry_the_terrabot_definition(
    recordings: dict[str, Path],
) -> None:
    with AnyReader([recordings["bag"]]) as reader:
        defs = {c.topic: c.msgdef.data for c in reader.connections}
    assert "int8 drive_mode" in defs[TOPICS["mode"]]
    assert "uint32 seq" in defs[TOPICS["mode"]]
    assert "uint8[] data" in defs[TOPICS["camera"]]


def test_message_contents_follow_reference(recordings: dict[str, Path]) -> None:
    lat_ms: dict[str, list[float]] = {role: [] for role in TOPICS}
    sizes: list[int] = []
    for topic, _msgtype, log_ns, msg in raw_messages(recordings["bag"]):
        role = ROLE_OF[topic]
        lat_ms[role].append((log_ns - stamp_ns(msg)) / 1e6)
        if role == "camera":
            if len(sizes) >= 60:
                continue
            assert msg.format == "jpeg"
            img = cv2.imdecode(np.asarray(msg.data), cv2.IMREAD_COLOR)
            assert img.shape == (240, 320, 3)
            sizes.append(len(msg.data))
        elif role == "lidar":
            assert len(msg.ranges) == 1081
            assert msg.angle_min == pytest.approx(-math.radians(135))
            assert msg.angle_max == pytest.approx(math.radians(135))
            assert msg.angle_increment == pytest.approx(math.radians(0.25))
            assert msg.range_min == pytest.approx(0.02) and msg.range_max == pytest.approx(30.0)
            finite = np.isfinite(msg.ranges)
            assert finite.mean() > 0.9
            assert (msg.ranges[finite] >= msg.range_min).all()
        elif role == "plan":
            xy = np.array([[p.position.x, p.position.y] for p in msg.poses])
            assert xy.shape == (19, 2)
            assert xy[0, 0] > 0.15
            np.testing.assert_allclose(np.hypot(*np.diff(xy, axis=0).T), 0.2, atol=0.01)
        else:
            assert msg.drive_mode in (1, 2)
    assert float(np.mean(sizes)) > 3_000  # draft frames: sizes of full ones are tested apart
    assert min(lat_ms["camera"]) >= 30 and max(lat_ms["camera"]) <= 61
    assert np.std(lat_ms["camera"]) > 3  # jittered, not constant
    for role in ("lidar", "plan", "mode"):
        assert min(lat_ms[role]) > 0 and max(lat_ms[role]) <= 7, role


def test_log_times_are_increasing_per_topic(recordings: dict[str, Path]) -> None:
    last: dict[str, int] = {}
    for topic, _t, log_ns, msg in raw_messages(recordings["ros2"]):
        assert log_ns > last.get(topic, -1)
        assert stamp_ns(msg) < log_ns
        last[topic] = log_ns
