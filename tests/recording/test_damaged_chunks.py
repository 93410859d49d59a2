"""Damaged chunks: an MCAP chunk whose CRC fails (damaged data that still decompress, or a
damaged CRC field) or whose data do not decompress is skipped whole, with a warning naming
the file, its byte offset, time range and message count, and counted for the shard's
skips; the rest of the recording is read. ROS1 chunks that do not decompress likewise.
A ROS2 metadata.yaml with a bad field names the file and the field."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from mcap.writer import CompressionType

from paad_data.errors import RecordingError, TopicError
from paad_data.extraction.run import extract
from paad_data.recording import open_recording
from paad_data.recording import ros1_scan as scan
from tests.recording import writers as w

_STORE = w.typestore(False)
_ITEMS = w.samples(_STORE, False, 8)
_TOPICS = sorted(w.TOPICS)


def _write(path: Path, compression: CompressionType) -> Path:
    return w.write_mcap(path, _ITEMS, _STORE, False, chunk_size=6000, compression=compression)


def _chunks(data: bytes) -> list[int]:
    """Offsets of the top-level chunk records."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 6:
            out.append(pos)
        if op in (2, 15):
            break
        pos += 9 + length
    return out


def _records_at(data: bytes, pos: int) -> tuple[int, int]:
    """(offset, length) of a chunk record's (compressed) records."""
    q = pos + 9 + 8 + 8 + 8 + 4
    (clen,) = struct.unpack_from("<I", data, q)
    q += 4 + clen
    (rlen,) = struct.unpack_from("<Q", data, q)
    return q + 8, rlen


def _read(path: Path) -> tuple[list[tuple[str, int, bytes]], tuple[str, ...], int]:
    with open_recording(path) as rec:
        got = [(m.topic, m.log_time_ns, bytes(m.data)) for m in rec.raw_messages(_TOPICS)]
        return got, rec.info.warnings, rec.damaged_skips(_TOPICS)


def _damaged(tmp_path: Path, compression: CompressionType, how: str,
             which: int = 3) -> tuple[Path, int]:
    good = _write(tmp_path / "good.mcap", compression)
    data = bytearray(good.read_bytes())
    pos = _chunks(bytes(data))[which]  # 3: after every definition (chunks hold them)
    start, length = _records_at(bytes(data), pos)
    if how == "zeroed":  # 400 bytes inside the records: still decompresses (uncompressed)
        mid = start + length // 2
        data[mid : mid + 400] = b"\0" * 400
    elif how == "crc":
        crc_at = pos + 9 + 24
        (crc,) = struct.unpack_from("<I", data, crc_at)
        struct.pack_into("<I", data, crc_at, crc ^ 0xDEADBEEF)
    else:  # the compressed data's first bytes: does not decompress
        data[start : start + 16] = bytes(b ^ 0xFF for b in data[start : start + 16])
    bad = tmp_path / f"bad-{how}.mcap"
    bad.write_bytes(bytes(data))
    return bad, pos


def _summary_removed(path: Path) -> Path:
    """The file without its summary (data end kept, footer pointing at none): scanned."""
    data = path.read_bytes()
    pos = 8
    while True:
        op, length = struct.unpack_from("<BQ", data, pos)
        pos += 9 + length
        if op == 15:
            break
    out = path.with_name("nosummary-" + path.name)
    out.write_bytes(data[:pos] + struct.pack("<BQQQI", 2, 20, 0, 0, 0) + data[:8])
    return out


@pytest.mark.parametrize(("compression", "how"), [
    (CompressionType.NONE, "zeroed"), (CompressionType.ZSTD, "crc"),
    (CompressionType.LZ4, "crc"), (CompressionType.LZ4, "undecompressable"),
    (CompressionType.ZSTD, "undecompressable")])
@pytest.mark.parametrize("scanned", [False, True])
def test_damaged_chunk_is_skipped_warned_and_counted(
        tmp_path: Path, compression: CompressionType, how: str, scanned: bool) -> None:
    good, _ = _read(_write(tmp_path / "ref.mcap", compression))[:2]
    bad, pos = _damaged(tmp_path, compression, how)
    if scanned:
        bad = _summary_removed(bad)
    got, warnings, skipped = _read(bad)
    lost = [m for m in good if m not in got]
    assert lost, "the damaged chunk's messages must not be read"
    assert all(m in good for m in got), "no damaged message reaches the reader"
    assert len(got) + len(lost) == len(good)
    assert skipped == len(lost)
    (text,) = [t for t in warnings if t.startswith("damaged chunk:")]
    assert bad.name in text and f"chunk at byte {pos}" in text
    assert f"its {len(lost)} messages" in text and " ns" in text
    assert ("CRC" in text) == (how in ("zeroed", "crc"))


def test_a_damaged_chunk_holding_definitions_loses_their_channels_loudly(
        tmp_path: Path) -> None:
    """Chunk 0 defines the channels: indexed, the summary's definitions read every later
    message; scanned, the later messages on those channels have no topic, and are said to
    be skipped (not left out in silence, nor counted as recovered)."""
    good, _ = _read(_write(tmp_path / "ref.mcap", CompressionType.ZSTD))[:2]
    bad, _ = _damaged(tmp_path, CompressionType.ZSTD, "crc", which=0)
    got, warnings, _ = _read(bad)
    assert 0 < len(got) < len(good) and all(m in good for m in got)
    assert not any("channels" in t for t in warnings)
    scanned_file = _summary_removed(bad)
    with open_recording(scanned_file) as rec:
        present = sorted(rec.info.topics)
        got = [(m.topic, m.log_time_ns, bytes(m.data)) for m in rec.raw_messages(present)]
        warnings, skipped = rec.info.warnings, rec.damaged_skips(present)
    assert set(present) < set(_TOPICS) and all(m in good for m in got) and skipped >= 1
    (orphans,) = [t for t in warnings if t.startswith("damaged: ")]
    assert "whose definitions were in a damaged chunk were skipped" in orphans
    n_orphans = int(orphans.split(": ")[2].split()[0])
    (chunk,) = [t for t in warnings if t.startswith("damaged chunk: ")]
    assert warnings.index(chunk) < warnings.index(orphans)
    in_chunk = int(chunk.split("; its ")[1].split()[0])
    assert n_orphans > 0 and len(got) + n_orphans + in_chunk == len(good)
    with pytest.raises(TopicError, match="or the topic was lost: a damaged chunk held the "
                                         "definitions"):
        extract([scanned_file], tmp_path / "ds", workers=1)


def test_intact_file_has_no_damage(tmp_path: Path) -> None:
    got, warnings, skipped = _read(_write(tmp_path / "ok.mcap", CompressionType.LZ4))
    assert len(got) == len(_ITEMS) and skipped == 0 and not warnings


def test_damaged_chunk_counted_in_extraction_skips_and_inspect(tmp_path: Path) -> None:
    from paad_data.extraction.inspect import inspect_recording
    from paad_data.extraction.run import extract
    from paad_data.store.index import complete_shards
    from tests.faults import corpus as c
    from tests.faults.test_skips import shard_of

    rec = c.tiny_mcap(tmp_path / "tiny.mcap")
    data = bytearray(rec.read_bytes())
    pos = _chunks(bytes(data))[3]
    struct.pack_into("<I", data, pos + 9 + 24,
                     struct.unpack_from("<I", data, pos + 9 + 24)[0] ^ 1)
    bad = tmp_path / "tiny-bad.mcap"
    bad.write_bytes(bytes(data))
    report = inspect_recording(bad)
    assert report["extract"]["skips"].get("damaged_chunk", 0) > 0
    assert any(t.startswith("damaged chunk: tiny-bad.mcap") for t in report["warnings"])
    extract([bad], tmp_path / "ds", workers=1)
    assert complete_shards(tmp_path / "ds")
    skips = shard_of(tmp_path / "ds").attrs["skips"]
    assert skips["damaged_chunk"] == report["extract"]["skips"]["damaged_chunk"]


def _bz2_bag(path: Path, compress: bool = True) -> tuple[Path, list[int]]:
    """A bz2-chunked (or uncompressed) ROS1 bag of the test messages, and its chunk
    records' data offsets."""
    from rosbags.rosbag1 import Writer as Writer1

    store = w.typestore(True)
    items = w.samples(store, True, 8)
    writer = Writer1(path)
    if compress:
        writer.set_compression(Writer1.CompressionFormat.BZ2)
    writer.chunk_threshold = 4096
    with writer:
        conns = {}
        for s in items:
            if s.topic not in conns:
                conns[s.topic] = writer.add_connection(s.topic, s.msgtype, typestore=store)
            writer.write(conns[s.topic], s.log_time_ns, store.serialize_ros1(s.msg, s.msgtype))
    chunks, _RECORD_STARTS[path] = [], []
    with path.open("rb") as src:
        src.seek(len(scan.ROS1_MAGIC))
        while True:
            start = src.tell()
            if (rec := scan.read_record(src)) is None:
                break
            if rec[0].get("op") == bytes([scan.OP_CHUNK]):
                chunks.append(src.tell() - len(rec[1]))
                _RECORD_STARTS[path].append(start)
    return path, chunks


_RECORD_STARTS: dict[Path, list[int]] = {}  # per bag of _bz2_bag: its chunk records' offsets


_ROS1_ITEMS = w.samples(w.typestore(True), True, 8)


def test_ros1_chunk_that_does_not_decompress_is_skipped(tmp_path: Path) -> None:
    items = _ROS1_ITEMS
    path, chunks = _bz2_bag(tmp_path / "rec.bag")
    data = bytearray(path.read_bytes())
    at = chunks[1] + 20
    data[at : at + 16] = bytes(b ^ 0xFF for b in data[at : at + 16])
    path.write_bytes(bytes(data))
    with open_recording(path) as rec:
        got = list(rec.raw_messages(_TOPICS))
        skipped = rec.damaged_skips(_TOPICS)
        warnings = rec.info.warnings
    assert skipped > 0 and len(got) + skipped == len(items)
    assert any(t.startswith("damaged chunk: rec.bag: the chunk at byte") for t in warnings)


def test_an_uncompressed_ros1_chunk_whose_records_do_not_parse_is_skipped(
        tmp_path: Path) -> None:
    """Bytes overwritten in an uncompressed chunk (no checksum in ROS1): the index still
    opens, a record in the chunk no longer parses; that chunk is skipped whole, warned
    about and counted, and the others are read."""
    path, chunks = _bz2_bag(tmp_path / "rec.bag", compress=False)
    data = bytearray(path.read_bytes())
    # The chunk's first message record (its connection records come first): its header
    # length becomes huge.
    at = data.index(b"\x04\x00\x00\x00op=\x02", chunks[1]) - 4
    assert at < chunks[2]
    data[at : at + 64] = b"\x5a" * 64
    path.write_bytes(bytes(data))
    with open_recording(path) as rec:
        got = list(rec.raw_messages(_TOPICS))
        skipped = rec.damaged_skips(_TOPICS)
        warnings = rec.info.warnings
    assert 0 < skipped < len(_ROS1_ITEMS) and len(got) + skipped == len(_ROS1_ITEMS)
    (text,) = [t for t in warnings if t.startswith("damaged chunk: rec.bag: the chunk at byte")]
    assert "its records do not parse" in text and f"its {skipped} messages" in text


def test_a_damaged_ros1_chunk_holding_connections_loses_them_loudly(tmp_path: Path) -> None:
    """Chunk 0 holds the connection records and the index section is cut off: the later
    chunks' messages on those connections have no topic, and are said to be skipped."""
    path, chunks = _bz2_bag(tmp_path / "rec.bag")
    data = bytearray(path.read_bytes())
    data[chunks[0] + 20 : chunks[0] + 36] = bytes(b ^ 0xFF for b in data[chunks[0] + 20 :
                                                                       chunks[0] + 36])
    last = chunks[-1]
    cut = tmp_path / "cut.bag"
    cut.write_bytes(bytes(data[: last + 1]))  # the last chunk cut, the index section gone
    with open_recording(cut) as rec:
        warnings = rec.info.warnings
        listed = rec.info.message_count
        got = list(rec.raw_messages(sorted(rec.info.topics)))
    first = _RECORD_STARTS[path][0]  # named by its record's offset, as indexed and MCAP
    assert any(t.startswith(f"damaged chunk: cut.bag: the chunk at byte {first} does not")
               for t in warnings), warnings
    (orphans,) = [t for t in warnings if t.startswith("damaged: cut.bag: ")]
    assert "whose definitions were in a damaged chunk were skipped" in orphans
    assert int(orphans.split(": ")[2].split()[0]) > 0
    assert len(got) == listed < len(_ROS1_ITEMS)
    assert any(f"{listed} messages recovered" in t for t in warnings)


@pytest.mark.parametrize(("text", "words"), [
    ("rosbag2_bagfile_information:\n  message_count: abc\n", ["message_count", "'abc'"]),
    ("", ["empty"]),
    ("rosbag2_bagfile_information:\n  relative_file_paths: 7\n", ["relative_file_paths"]),
])
def test_bad_metadata_names_the_file_and_field(tmp_path: Path, text: str,
                                               words: list[str]) -> None:
    folder = w.write_ros2(tmp_path / "bag", _ITEMS, _STORE, "mcap")
    (folder / "metadata.yaml").write_text(text)
    with pytest.raises(RecordingError) as err:
        open_recording(folder)
    message = str(err.value)
    assert "metadata.yaml" in message and "\n" not in message
    assert all(word in message for word in words)
    assert "NoneType" not in message and "invalid literal" not in message


def test_bare_storage_file_warns_about_its_name(tmp_path: Path) -> None:
    folder = w.write_ros2(tmp_path / "bag", _ITEMS, _STORE, "sqlite3")
    (folder / "metadata.yaml").unlink()
    (db,) = folder.glob("*.db3")
    with open_recording(db) as rec:
        (text,) = [t for t in rec.info.warnings if "metadata.yaml" in t]
    assert f"named {db.name}" in text and folder.name in text


def test_the_nothing_recovered_error_mentions_messages_without_definitions() -> None:
    from paad_data.recording.base import orphan_note

    assert orphan_note({}, "channels") == ""
    assert orphan_note({4: 3, 2: 5}, "connections") == (
        " (besides 8 on connections 2, 4, which are never defined: their definitions were "
        "lost with a damaged chunk or are missing)")
