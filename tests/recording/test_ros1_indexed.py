"""ROS1 bags read straight from their chunks through rosbags' index: the same messages,
bytes and order as rosbags' own ``messages()``, ties in time included."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag1 import Reader

from paad_data.recording import open_recording
from tests.recording.writers import TOPICS, samples, typestore, write_ros1


def _ours(path: Path, topics: list[str]) -> list[tuple[str, int, bytes]]:
    with open_recording(path) as rec:
        return [(m.topic, m.log_time_ns, bytes(m.data)) for m in rec.raw_messages(topics)]


def _rosbags(path: Path, topics: list[str]) -> list[tuple[str, int, bytes]]:
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        return [(c.topic, t, bytes(d)) for c, t, d in reader.messages(connections=conns)]


@pytest.mark.parametrize("chunk_bytes", [256, 4096, 1 << 20])
def test_same_messages_and_order_as_rosbags(tmp_path: Path, chunk_bytes: int) -> None:
    store = typestore(ros1=True)
    items = samples(store, ros1=True, n=12)
    # Ties across topics, at the time of the message written before: a camera frame and
    # the mode message after it, and a mode message and the next scan (written later but
    # of an earlier connection: rosbags puts it first).
    items = [s._replace(log_time_ns=items[i - 1].log_time_ns)
             if i % 4 == 3 or (i % 8 == 4) else s for i, s in enumerate(items)]
    bag = write_ros1(tmp_path / "ties.bag", items, store, chunk_bytes=chunk_bytes)
    topics = list(TOPICS)
    ours = _ours(bag, topics)
    assert len(ours) == len(items)
    assert ours == _rosbags(bag, topics)
    assert _ours(bag, topics[:2]) == _rosbags(bag, topics[:2])


def test_a_chunk_with_a_damaged_record_is_skipped_whole_naming_the_file(
        tmp_path: Path) -> None:
    """A message record of the (only) chunk no longer parses: the chunk is skipped whole,
    before any of its messages is given, and the count of its messages is known."""
    store = typestore(ros1=True)
    items = samples(store, ros1=True)
    bag = write_ros1(tmp_path / "d.bag", items, store, chunk_bytes=1 << 20)
    data = bytearray(bag.read_bytes())
    at = data.rfind(b"op=\x02")  # the last message record's header, inside the chunk
    assert at > 0
    data[at : at + 4] = b"op=\x09"
    bag.write_bytes(bytes(data))
    topics = list(TOPICS)
    with open_recording(bag) as rec:
        got = list(rec.raw_messages(topics))
        skipped = rec.damaged_skips(topics)
        warnings = rec.info.warnings
    assert got == [] and skipped == len(items)
    (text,) = [t for t in warnings if t.startswith("damaged chunk: d.bag: the chunk at byte")]
    assert "its records do not parse" in text and "\n" not in text


def test_chunks_that_overlap_in_time_are_checked_once_not_on_every_switch(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two topics written one after the other: their chunks overlap in time, and reading
    both switches chunk on nearly every message. Each chunk's records are checked on its
    first load only, so the records parsed stay linear in the messages (they were
    quadratic in the chunk size: 269 s for 40,000 messages)."""
    from paad_data.recording import ros1_scan

    store = typestore(ros1=True)
    items = samples(store, ros1=True, n=12)
    first = [s for s in items if s.topic == items[0].topic]
    second = [s._replace(topic=items[1].topic, msgtype=items[1].msgtype, msg=items[1].msg)
              for s in items if s.topic == items[1].topic]
    n = min(len(first), len(second))
    ordered = [s._replace(log_time_ns=1_000 + 2 * i) for i, s in enumerate(first[:n])]
    ordered += [s._replace(log_time_ns=1_001 + 2 * i) for i, s in enumerate(second[:n])]
    bag = write_ros1(tmp_path / "inter.bag", ordered * 20, store, chunk_bytes=4096)
    calls = 0
    real = ros1_scan.message_at

    def counting(*args: object) -> object:
        nonlocal calls
        calls += 1
        return real(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(ros1_scan, "message_at", counting)
    topics = [first[0].topic, second[0].topic]
    got = _ours(bag, topics)
    assert len(got) == 40 * n
    assert calls <= 2 * len(got), (calls, len(got))
    assert got == _rosbags(bag, topics)


def test_overlapping_chunks_are_decompressed_once_each(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Two topics written one after the other: the entries alternate between a chunk of
    each, and each chunk is held until its last message, not decompressed at every switch
    (bz2 bags took 51 s for 10,000 messages)."""
    from paad_data.recording.ros1 import Ros1Bag

    store = typestore(ros1=True)
    items = samples(store, ros1=True, n=40)
    topics = sorted({s.topic for s in items})[:2]
    one = [s for s in items if s.topic == topics[0]]
    two = [s for s in items if s.topic == topics[1]]
    n = min(len(one), len(two))
    ordered = [s._replace(log_time_ns=1_000 + 2 * i) for i, s in enumerate(one[:n])]
    ordered += [s._replace(log_time_ns=1_001 + 2 * i) for i, s in enumerate(two[:n])]
    bag = write_ros1(tmp_path / "overlap.bag", ordered, store, chunk_bytes=2048)
    with Reader(bag) as reader:
        n_chunks = len(reader.chunks)
    assert n_chunks >= 4
    calls = 0
    real = Ros1Bag._decompressed

    def counting(self: Ros1Bag, pos: int) -> memoryview:
        nonlocal calls
        calls += 1
        return real(self, pos)

    monkeypatch.setattr(Ros1Bag, "_decompressed", counting)
    got = _ours(bag, topics)
    assert len(got) == 2 * n and got == _rosbags(bag, topics)
    assert calls == n_chunks
