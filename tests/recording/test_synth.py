"""The synthetic writer's recordings, in every format, read back with the same content."""

from __future__ import annotations

from pathlib import Path

import pytest

from paad_data.recording import find_recordings, header_stamp_ns, open_recording

synth = pytest.importorskip("paad_data.synth")


def _digest(path: Path) -> tuple[dict[str, tuple[str, int]], list[tuple[object, ...]]]:
    with open_recording(path) as rec:
        info = rec.info
        assert info.warnings == ()
        rows: list[tuple[object, ...]] = []
        for m in rec.messages(list(info.topics)):
            msg = m.msg
            if m.topic == synth.TOPICS["lidar"]:
                body: object = msg.ranges.tobytes()
            elif m.topic == synth.TOPICS["camera"]:
                body = msg.data.tobytes()
            elif m.topic == synth.TOPICS["plan"]:
                body = tuple((p.position.x, p.position.y) for p in msg.poses)
            else:
                body = int(msg.drive_mode)
            rows.append((m.topic, m.log_time_ns, header_stamp_ns(msg), body))
    return {n: (t.msgtype, t.count) for n, t in info.topics.items()}, rows


def test_synthetic_formats_agree(tmp_path: Path) -> None:
    digests = {}
    for fmt in synth.FORMATS:
        synth.synthesize(tmp_path / fmt, days=1, recordings_per_day=1, minutes=0.05,
                         fmt=fmt, seed=11)
        (path,) = find_recordings([tmp_path / fmt])
        digests[fmt] = _digest(path)
    topics, rows = digests["bag"]
    assert {t: mt for t, (mt, _) in topics.items()} == {
        synth.TOPICS[r]: synth.MSGTYPES[r] for r in synth.TOPICS}
    assert len(rows) == sum(n for _, n in topics.values()) > 0
    for fmt, digest in digests.items():
        assert digest == digests["bag"], fmt
