"""Every layout opens, summarises and decodes the same content."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from paad_data.recording import find_recordings, header_stamp_ns, open_recording
from tests.recording import writers as w

SUPPORTED = w.LAYOUTS


def _content(msg: object, topic: str) -> tuple[object, ...]:
    """The fields the extractor uses, comparable across ROS1 and ROS2."""
    m: object = msg
    stamp = header_stamp_ns(m)
    if topic == w.SCAN:
        return (stamp, m.range_max, m.ranges.dtype.str, m.ranges.tolist())  # type: ignore[attr-defined]
    if topic == w.PLAN:
        return (stamp, [(p.position.x, p.position.y) for p in m.poses])  # type: ignore[attr-defined]
    if topic == w.CAMERA:
        return (stamp, m.format, m.data.dtype.str, m.data.tobytes())  # type: ignore[attr-defined]
    return (stamp, m.drive_mode, m.robot_controller_selection)  # type: ignore[attr-defined]


@pytest.mark.parametrize("layout", SUPPORTED)
def test_layout_info_and_messages(tmp_path: Path, layout: str) -> None:
    path, items = w.write_layout(layout, tmp_path)
    with open_recording(path) as rec:
        info = rec.info
        assert info.format == layout
        assert {n: t.msgtype for n, t in info.topics.items()} == w.TOPICS
        assert all(t.count == w.N_EACH for t in info.topics.values())
        assert info.message_count == len(items)
        assert info.start_ns == items[0].log_time_ns
        assert info.end_ns == items[-1].log_time_ns
        assert info.warnings == ()
        got = list(rec.messages(list(w.TOPICS)))
    assert [(m.topic, m.log_time_ns) for m in got] == [(s.topic, s.log_time_ns) for s in items]
    assert [_content(m.msg, m.topic) for m in got] == [_content(s.msg, s.topic) for s in items]
    scan = next(m.msg for m in got if m.topic == w.SCAN)
    assert isinstance(scan.ranges, np.ndarray)
    assert scan.ranges.dtype == np.float32
    image = next(m.msg for m in got if m.topic == w.CAMERA)
    assert isinstance(image.data, np.ndarray)
    assert image.data.dtype == np.uint8


@pytest.mark.parametrize("layout", SUPPORTED)
def test_topic_subset_in_time_order(tmp_path: Path, layout: str) -> None:
    path, items = w.write_layout(layout, tmp_path)
    with open_recording(path) as rec:
        got = [(m.topic, m.log_time_ns) for m in rec.messages([w.MODE, w.SCAN])]
    want = [(s.topic, s.log_time_ns) for s in items if s.topic in (w.MODE, w.SCAN)]
    assert got == want


def test_header_stamp_ns(tmp_path: Path) -> None:
    path, _ = w.write_layout("ros1", tmp_path)
    with open_recording(path) as rec:
        stamps = [header_stamp_ns(m.msg) for m in rec.messages([w.MODE])]
    # The first Terrabot has a zero stamp; the others carry the sample time.
    assert stamps[0] == 0
    assert stamps[1:] == [w.START_NS + i * 100_000_000 for i in range(1, w.N_EACH)]
    assert header_stamp_ns(object()) == 0


def test_find_recordings(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    bag, _ = w.write_layout("ros1", tmp_path / "a")
    (tmp_path / "a" / "rec.truth.json").write_text("{}")
    (tmp_path / "a" / "notes.txt").write_text("hello")
    found = find_recordings([tmp_path, bag])
    assert found == [bag]
