"""A damaged summary or index: the counts listed are the counts read (found by the fuzz)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from paad_data.recording import open_recording
from tests.recording import writers as w

_PREFIX = struct.Struct("<BQ")
OP_FOOTER, OP_CHUNK_INDEX, OP_STATISTICS = 0x02, 0x08, 0x0B


def _mcap_summary_records(data: bytes) -> dict[int, list[int]]:
    """Offsets of the summary section's records by opcode (from the footer)."""
    footer = len(data) - 8 - _PREFIX.size - 20
    op, _ = _PREFIX.unpack_from(data, footer)
    assert op == OP_FOOTER
    (pos,) = struct.unpack_from("<Q", data, footer + _PREFIX.size)
    found: dict[int, list[int]] = {}
    while pos < footer:
        op, length = _PREFIX.unpack_from(data, pos)
        found.setdefault(op, []).append(pos)
        pos += _PREFIX.size + length
    return found


def _read(path: Path) -> tuple[int, int, int, tuple[str, ...]]:
    """(listed before reading, read, listed after reading, warnings)."""
    with open_recording(path) as rec:
        before = rec.info.message_count
        n = sum(1 for _ in rec.messages(list(rec.info.topics)))
        return before, n, rec.info.message_count, rec.info.warnings


def _flip(path: Path, pos: int, bits: int, out: Path) -> Path:
    data = bytearray(path.read_bytes())
    data[pos] ^= bits
    out.write_bytes(bytes(data))
    return out


@pytest.mark.parametrize("layout", ["mcap-ros2", "mcap-ros1"])
@pytest.mark.parametrize("where", ["chunk_offset", "channel_count", "total_count"])
def test_mcap_damaged_summary_is_scanned(tmp_path: Path, layout: str, where: str) -> None:
    path, items = w.write_layout(layout, tmp_path, n=3)
    data = path.read_bytes()
    records = _mcap_summary_records(data)
    assert len(records[OP_CHUNK_INDEX]) >= 2
    stats = records[OP_STATISTICS][0]
    body = stats + _PREFIX.size
    (stats_len,) = struct.unpack_from("<Q", data, stats + 1)
    if where == "chunk_offset":  # the last chunk index's chunk_start_offset, high byte
        pos, bits = records[OP_CHUNK_INDEX][-1] + _PREFIX.size + 8 + 8 + 7, 0x01
    elif where == "channel_count":  # the last channel's message count, low byte
        pos, bits = body + stats_len - 8, 0x01
    else:  # message_count, low byte
        pos, bits = body, 0x01
    damaged = _flip(path, pos, bits, tmp_path / "damaged.mcap")
    before, n, after, warnings = _read(damaged)
    assert before == n == after == len(items)
    assert any("summary section is cut off or damaged" in x for x in warnings), warnings


def test_ros1_damaged_chunk_info_is_scanned(tmp_path: Path) -> None:
    path, items = w.write_layout("ros1", tmp_path, n=3)
    # The file ends with the chunk infos; their data are (connection, count) u32 pairs,
    # so the last 4 bytes are a count.
    damaged = _flip(path, path.stat().st_size - 4, 0x01, tmp_path / "damaged.bag")
    before, n, after, warnings = _read(damaged)
    assert before == n == after == len(items)
    assert any("index is cut off or damaged" in x for x in warnings), warnings


@pytest.mark.parametrize("layout", ["ros1", "mcap-ros2"])
def test_intact_index_is_used(tmp_path: Path, layout: str) -> None:
    path, items = w.write_layout(layout, tmp_path, n=3)
    before, n, after, warnings = _read(path)
    assert before == n == after == len(items)
    assert warnings == ()
