"""MCAP files (standalone, or the storage files of a ROS2 bag folder).

Reads chunks by their summary index when it is intact, else by a linear scan that stops at
the first incomplete record (a truncated file). A summary may be minimal (every summary
group is optional): Channel and Schema records it does not repeat are found in the data
section, per-channel counts it lacks in the message indexes or the chunks; that is still
a read through the index, and no damage. Messages are decoded with rosbags, which
gives numpy arrays; ROS1-encoded MCAP (which rosbags' AnyReader refuses) is decoded with
``deserialize_ros1`` from the schema text the file carries.
"""

from __future__ import annotations

import io
import logging
import struct
import zlib
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import lz4.frame  # type: ignore[import-untyped]
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema
from mcap.summary import Summary

from paad_data.errors import PaadError, TruncatedRecordingError
from paad_data.recording.base import DEFINITIONS_LOST, RawMessage, orphan_note
from paad_data.recording.merge import merge_chunks
from paad_data.recording.reader import RecordingReader, TopicSpec, describe
from paad_data.recording.types import (
    ENC_CDR,
    ENC_ROS1,
    ROS_SCHEMA_ENCODINGS,
    Definition,
    normalize_msgtype,
)

log = logging.getLogger(__name__)

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_DATA_END = 7, 0x0F
_PREFIX = struct.Struct("<BQ")
_INDEX_HEAD = struct.Struct("<BQHI")  # message index: prefix, channel id, records length
_FOOTER = struct.Struct("<BQQQI")  # prefix, summary start, summary offset start, crc
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MAX_CHUNK = 1 << 31  # a (decompressed) chunk larger than this is damage, not data
_SEGMENT_MSGS = 2000  # loose top-level messages are read in groups of this many


def _format_name(profiles: set[str], encodings: set[str]) -> str:
    """``mcap-ros1`` or ``mcap-ros2`` for ROS data (by the profile, else the message
    encodings), ``mcap`` for a file that holds no ROS data and has no ROS profile."""
    if "ros1" in profiles or (ENC_ROS1 in encodings and ENC_CDR not in encodings):
        return "mcap-ros1"
    if "ros2" in profiles or ENC_CDR in encodings:
        return "mcap-ros2"
    return "mcap"


class _NoIndexError(ValueError):
    """A file written without a summary index (legitimate, not damage)."""


class DamagedChunkError(ValueError):
    """A chunk record that is whole but whose contents are damaged: its CRC fails, its
    data do not decompress (to the stated size) or its records do not parse."""


@dataclass
class _Damage:
    """A damaged chunk the scan stepped over: why, and the times its header states."""

    reason: str
    times: tuple[int, int] | None
    # Per channel, from the message index records that follow the chunk; empty: none did.
    counts: dict[int, int] = field(default_factory=dict)


@dataclass
class _IndexCount:
    """A top-level message index record met by the scan: its channel's count."""

    channel_id: int
    count: int


@dataclass
class Segment:
    """A byte range of one file holding messages: one chunk, or loose messages."""

    file_idx: int
    offset: int
    length: int
    start_ns: int
    channels: frozenset[int] | None  # None: not indexed, may hold any channel
    chunk: bool = False  # one chunk record (else loose top-level messages)
    index: ChunkIndex | None = None  # the summary's entry for the chunk, if read by it


@dataclass
class _FileIndex:
    channels: dict[int, Channel]
    schemas: dict[int, Schema]
    counts: dict[int, int]
    start_ns: int
    end_ns: int
    profile: str
    indexed: bool = False  # read through the summary's chunk index (else scanned)
    # Chunks found damaged while opening: (offset, reason, time range).
    bad: list[tuple[int, str, tuple[int, int] | None]] = field(default_factory=list)


def _records(buf: bytes) -> Iterator[tuple[int, bytes]]:
    """Top-level ``(opcode, body)`` records of a byte range."""
    pos = 0
    while pos + _PREFIX.size <= len(buf):
        op, length = _PREFIX.unpack_from(buf, pos)
        body = buf[pos + _PREFIX.size : pos + _PREFIX.size + length]
        if len(body) < length:
            raise ValueError("record cut off")
        yield op, body
        pos += _PREFIX.size + length


def _decompress(chunk: Chunk) -> bytes:
    """A chunk's records, decompressed and checked against the chunk's CRC (where it
    states one: 0 means none, as the specification says)."""
    if chunk.uncompressed_size > _MAX_CHUNK:
        raise DamagedChunkError(f"it claims {chunk.uncompressed_size} bytes")
    if chunk.compression not in ("zstd", "lz4", ""):
        # Not damage: a compression this reader does not know (refused as before).
        raise ValueError(f"chunk compression {chunk.compression!r} is not supported")
    try:
        if chunk.compression == "zstd":
            data = bytes(zstandard.decompress(chunk.data,
                                              max_output_size=chunk.uncompressed_size))
        elif chunk.compression == "lz4":
            data = bytes(lz4.frame.decompress(chunk.data))
        else:
            data = chunk.data
    except Exception as err:  # zstd's and lz4's errors on damaged data
        raise DamagedChunkError(f"its {chunk.compression} data do not decompress "
                                f"({describe(err)})") from err
    if len(data) != chunk.uncompressed_size:
        raise DamagedChunkError(f"it decompresses to {len(data)} bytes, not the "
                                f"{chunk.uncompressed_size} it states")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise DamagedChunkError(f"its CRC does not match (stated {chunk.uncompressed_crc:#010x}"
                                f", computed {zlib.crc32(data):#010x})")
    return data


def _chunk_records(body: bytes) -> list[object]:
    """A chunk's records, all parsed before any is used (a damaged chunk yields none:
    DamagedChunkError); messages are parsed here directly (mcap's stream parser is the
    slowest part of reading otherwise), other records with mcap's classes."""
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
    except Exception as err:
        raise DamagedChunkError(f"its header does not parse ({describe(err)})") from err
    data = _decompress(chunk)
    try:
        return _parse_chunk(data)
    except Exception as err:
        raise DamagedChunkError(f"its records do not parse ({describe(err)})") from err


def _parse_chunk(data: bytes) -> list[object]:
    out: list[object] = []
    for op, rec in _records(data):
        if op == OP_MESSAGE:
            if len(rec) < _MSG_HEAD.size:
                raise ValueError("message record too short")
            channel_id, sequence, log_time, publish_time = _MSG_HEAD.unpack_from(rec)
            out.append(Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                               publish_time=publish_time, data=rec[_MSG_HEAD.size :]))
        elif op in (OP_SCHEMA, OP_CHANNEL):
            out.extend(_messages_in(op, rec))
    return out


def _chunk_times(body: bytes) -> tuple[int, int] | None:
    """The message time range a chunk record's header states (None if too short)."""
    return struct.unpack_from("<QQ", body) if len(body) >= 16 else None


class _RecordScan:
    """Top-level records of a file from its start; stops at the first incomplete one.

    Yields ``(offset, opcode, length, records inside, damage)``; a whole chunk record
    whose contents are damaged (``DamagedChunkError``) yields no records and ``damage``
    says why, and the scan goes on after it; a message index record yields its count
    (``_IndexCount``). Afterwards ``end`` is the byte after the last complete record and
    ``complete`` says whether the data section ended cleanly.
    """

    def __init__(self, file: Path, src: BinaryIO) -> None:
        self._file, self._src = file, src
        self.end = len(MAGIC)
        self.complete = False

    def __iter__(self) -> Iterator[tuple[int, int, int, Sequence[object], _Damage | None]]:
        self._src.seek(self.end)
        while True:
            head = self._src.read(_PREFIX.size)
            if len(head) < _PREFIX.size:
                return
            op, length = _PREFIX.unpack(head)
            body = self._src.read(length) if length <= _MAX_CHUNK else b""
            if len(body) < length:
                return
            damage = None
            try:
                records: Sequence[object] = list(_messages_in(op, body))
                if op == OP_MESSAGE_INDEX and len(body) >= 6:
                    channel_id, records_len = struct.unpack_from("<HI", body)
                    records = [_IndexCount(channel_id, records_len // 16)]
            except DamagedChunkError as err:  # whole, so the next record can be read
                records, damage = [], _Damage(str(err), _chunk_times(body))
            except Exception as err:  # a damaged record ends what can be read
                log.debug("%s: scan stopped at byte %d: %s", self._file, self.end, err)
                return
            pos, self.end = self.end, self.end + _PREFIX.size + length
            if op in (OP_DATA_END, OP_FOOTER):
                self.complete = True
                return
            yield pos, op, _PREFIX.size + length, records, damage


def _messages_in(op: int, body: bytes) -> Iterator[object]:
    """Records held by a top-level record: a chunk's contents, or the record itself."""
    if op == OP_CHUNK:
        yield from _chunk_records(body)
    elif op == OP_MESSAGE:
        yield Message.read(ReadDataStream(io.BytesIO(body)), len(body))
    elif op == OP_SCHEMA:
        yield Schema.read(ReadDataStream(io.BytesIO(body)))
    elif op == OP_CHANNEL:
        yield Channel.read(ReadDataStream(io.BytesIO(body)))


def check_summary(summary: Summary, size: int) -> None:
    """Raise ValueError where a summary disagrees with itself or with the file's size.

    Counts and chunk indexes are what reading trusts; a flipped byte in them would make
    the reader yield other counts than it listed, so such a summary is not used. The
    summary need not repeat the Channel and Schema records, nor hold Statistics (the
    specification makes every summary group optional): what it lacks is read from the
    chunks it indexes, and the channels are checked once they are known
    (``check_channels``).
    """
    stats = summary.statistics
    if stats is not None:
        if sum(stats.channel_message_counts.values()) != stats.message_count \
                and stats.channel_message_counts:
            raise ValueError("per-channel message counts do not add up to the message count")
        if stats.chunk_count != len(summary.chunk_indexes):
            raise ValueError(f"{stats.chunk_count} chunks counted but "
                             f"{len(summary.chunk_indexes)} indexed")
    for ci in summary.chunk_indexes:
        end = ci.chunk_start_offset + ci.chunk_length
        if end > size or ci.chunk_start_offset < len(MAGIC):
            raise ValueError("chunk index points outside the file")
        if end + ci.message_index_length > size or any(
                not end <= off <= size - _INDEX_HEAD.size
                for off in ci.message_index_offsets.values()):
            raise ValueError("chunk index points to message indexes outside the file")
        holds_messages = ci.message_end_time or ci.message_index_offsets
        if holds_messages and ci.message_start_time > ci.message_end_time:
            raise ValueError("chunk index times are reversed")
        if stats is not None and holds_messages and not (
                stats.message_start_time <= ci.message_start_time
                <= ci.message_end_time <= stats.message_end_time):
            raise ValueError("chunk index times lie outside the recording's")


def _orphans(ix: _FileIndex) -> dict[int, int]:
    """The message counts of channels without a definition, taken out of ``ix.counts``:
    there is no topic to read them as."""
    orphans = {cid: n for cid, n in ix.counts.items() if cid not in ix.channels}
    for cid in orphans:
        del ix.counts[cid]
    return orphans


def _track_damage(bad_chunks: list[tuple[int, _Damage]], last_chunk: int, pos: int,
                  damage: _Damage | None, records: Sequence[object]) -> int:
    """The scan met a damaged chunk (kept) or a message index record (counted for the
    damaged chunk it follows); returns the offset of the last chunk met."""
    if damage is not None:
        bad_chunks.append((pos, damage))
        return pos
    if bad_chunks and bad_chunks[-1][0] == last_chunk:
        for rec in records:
            if isinstance(rec, _IndexCount):
                bad_chunks[-1][1].counts[rec.channel_id] = rec.count
    return last_chunk


def _chunk_warning(file: Path, pos: int, reason: str, *, times: tuple[int, int] | None,
                   counts: dict[str, int] | None, origin_ns: int | None) -> str:
    """The warning for a damaged chunk: file, byte offset, time range, messages lost."""
    when = ""
    if times is not None:
        when = f" (messages logged {times[0]}..{times[1]} ns"
        if origin_ns is not None and times[0] >= origin_ns:
            when += (f", {(times[0] - origin_ns) / 1e9:.1f}-{(times[1] - origin_ns) / 1e9:.1f}"
                     " s after the start")
        when += ")"
    if counts is None:
        lost = "its messages (how many is unknown: no message index) were skipped"
    else:
        per = ", ".join(f"{n} on {t}" for t, n in sorted(counts.items()))
        lost = f"its {sum(counts.values())} messages ({per or 'none'}) were skipped"
    return f"damaged chunk: {file.name}: the chunk at byte {pos}{when}: {reason}; {lost}"


def _keep_definition(ix: _FileIndex, rec: object) -> None:
    """Keep a Schema or Channel record (the first of an id wins, as in the summary)."""
    if isinstance(rec, Schema):
        ix.schemas.setdefault(rec.id, rec)
    elif isinstance(rec, Channel):
        ix.channels.setdefault(rec.id, rec)


def check_channels(counts: dict[int, int], chunk_indexes: Sequence[ChunkIndex],
                   channels: dict[int, Channel]) -> None:
    """Raise ValueError where the counts or chunk indexes name a channel the file lacks."""
    if not {c for c, n in counts.items() if n} <= channels.keys():
        raise ValueError("message counts name channels the file does not hold")
    for ci in chunk_indexes:
        if not ci.message_index_offsets.keys() <= channels.keys():
            raise ValueError("chunk index names channels the file does not hold")


def _read_at(src: BinaryIO, offset: int, length: int) -> bytes:
    src.seek(offset)
    data = src.read(length)
    if len(data) < length:
        raise ValueError(f"record at byte {offset} is cut off")
    return data


def _index_counts(src: BinaryIO, ci: ChunkIndex) -> dict[int, int]:
    """Per-channel message counts of one chunk from its message index records (their
    headers only: each entry is 16 bytes)."""
    counts: dict[int, int] = {}
    for cid, off in ci.message_index_offsets.items():
        op, _, channel_id, records_len = _INDEX_HEAD.unpack(
            _read_at(src, off, _INDEX_HEAD.size))
        if op != OP_MESSAGE_INDEX or channel_id != cid or records_len % 16:
            raise ValueError(f"no message index of channel {cid} at byte {off}")
        counts[cid] = records_len // 16
    return counts


class McapStore(RecordingReader):
    """One or several MCAP files read as one recording (a split ROS2 bag)."""

    def __init__(self, path: Path, files: Sequence[Path], msg_dirs: Sequence[Path] = (),
                 format_name: str | None = None,
                 decompress: Callable[[bytes], bytes] | None = None) -> None:
        super().__init__(path, msg_dirs)
        self._files = list(files)
        # Each message's data compressed on its own (a ROS2 bag's compression_mode message).
        self._decompress = decompress
        self._segments: list[Segment] = []
        self._topic_of: dict[tuple[int, int], str] = {}
        indexes = [self._index_file(i, f) for i, f in enumerate(self._files)]
        self._build_specs(indexes)
        # The files' header profiles as they state them ("ros1", "ros2", "" or any other).
        self.profile = ",".join(dict.fromkeys(ix.profile for ix in indexes))
        # The files read by a linear scan: no chunk index, or a damaged summary.
        self.scanned = [f.name for f, ix in zip(self._files, indexes, strict=True)
                        if not ix.indexed]
        if format_name is None:
            format_name = _format_name({ix.profile for ix in indexes},
                                       {s.encoding for s in self._specs.values()})
        self.format_name = format_name

    # -- opening ------------------------------------------------------------------------
    def _index_file(self, idx: int, file: Path) -> _FileIndex:
        with file.open("rb") as src:
            if src.read(len(MAGIC)) != MAGIC:
                raise ValueError(f"{file} does not start with the MCAP magic")
            src.seek(0)
            damaged = ""
            try:
                return self._index_from_summary(idx, src)
            except _NoIndexError as err:
                log.debug("%s: %s; scanning", file, err)
            except Exception as err:  # damaged summary: scan the records instead
                log.debug("%s: damaged summary (%s); scanning", file, err)
                damaged = describe(err)
            src.seek(0)
            return self._index_by_scan(idx, file, src, damaged)

    def _index_from_summary(self, idx: int, src: BinaryIO) -> _FileIndex:
        reader = make_reader(src)
        profile = reader.get_header().profile
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes:
            raise _NoIndexError("no summary with chunk indexes")
        size = src.seek(0, io.SEEK_END)
        check_summary(summary, size)
        chunks = sorted(summary.chunk_indexes, key=lambda ci: ci.chunk_start_offset)
        ix = _FileIndex(dict(summary.channels), dict(summary.schemas), {}, 0, 0, profile,
                        indexed=True)
        stats = summary.statistics
        if stats is not None and (stats.channel_message_counts or not stats.message_count):
            ix.counts = dict(stats.channel_message_counts)
            ix.start_ns, ix.end_ns = stats.message_start_time, stats.message_end_time
        else:  # no per-channel counts: the message indexes (or the chunks) have them
            self._count_chunks(src, chunks, ix)
        self._find_definitions(src, size, chunks, ix,
                               stats.channel_count if stats is not None else 0)
        check_channels(ix.counts, chunks, ix.channels)
        bad = {pos for pos, _, _ in ix.bad}
        for pos, reason, times in ix.bad:  # not counted: the specs list without them
            self.lose(_chunk_warning(self._files[idx], pos, reason, times=times, counts=None,
                                     origin_ns=None), None, listed=False)
        # Only a summary that passed every check adds segments: a damaged one must leave
        # nothing behind for the scan that replaces it.
        self._segments.extend(
            Segment(idx, ci.chunk_start_offset, ci.chunk_length, ci.message_start_time,
                    frozenset(ci.message_index_offsets) or None, chunk=True, index=ci)
            for ci in chunks if ci.chunk_start_offset not in bad)
        return ix

    @staticmethod
    def _count_chunks(src: BinaryIO, chunks: Sequence[ChunkIndex], ix: _FileIndex) -> None:
        """Per-channel counts and the time range from the chunk indexes: each chunk's
        message index records, or, for a chunk written without them, its records."""
        start_ns, end_ns = 2**63 - 1, 0
        for ci in chunks:
            if ci.message_index_offsets:
                counts = _index_counts(src, ci)
            else:
                counts = {}
                body = _read_at(src, ci.chunk_start_offset, ci.chunk_length)[_PREFIX.size :]
                try:
                    records = _chunk_records(body)
                except DamagedChunkError as err:  # skipped, its messages not counted
                    ix.bad.append((ci.chunk_start_offset, str(err),
                                   (ci.message_start_time, ci.message_end_time)))
                    continue
                for rec in records:
                    if isinstance(rec, Message):
                        counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
                    else:
                        _keep_definition(ix, rec)
            for cid, n in counts.items():
                ix.counts[cid] = ix.counts.get(cid, 0) + n
            if sum(counts.values()):
                start_ns = min(start_ns, ci.message_start_time)
                end_ns = max(end_ns, ci.message_end_time)
        if sum(ix.counts.values()):
            ix.start_ns, ix.end_ns = start_ns, end_ns

    @staticmethod
    def _find_definitions(src: BinaryIO, size: int, chunks: Sequence[ChunkIndex],
                          ix: _FileIndex, n_channels: int) -> None:
        """The Channel and Schema records that the summary does not repeat, from the data
        section: its top-level records are walked by their headers, and only chunks are
        read (decompressed) until nothing is missing. Definitions precede their first use,
        so that is usually the first chunk."""

        wanted = {c for c, n in ix.counts.items() if n}
        wanted.update(c for ci in chunks for c in ci.message_index_offsets)

        def missing() -> bool:
            return (not wanted <= ix.channels.keys() or len(ix.channels) < n_channels
                    or any(ch.schema_id and ch.schema_id not in ix.schemas
                           for ch in ix.channels.values()))

        if not missing():
            return
        _, _, summary_start, _, _ = _FOOTER.unpack(
            _read_at(src, size - len(MAGIC) - _FOOTER.size, _FOOTER.size))
        end = summary_start or size
        pos = len(MAGIC)
        while pos + _PREFIX.size <= end:
            op, length = _PREFIX.unpack(_read_at(src, pos, _PREFIX.size))
            if op in (OP_DATA_END, OP_FOOTER):
                return
            if pos + _PREFIX.size + length > end:
                raise ValueError(f"a record at byte {pos} runs past the data section")
            if op in (OP_SCHEMA, OP_CHANNEL, OP_CHUNK):
                if length > _MAX_CHUNK:
                    raise ValueError(f"a record at byte {pos} claims {length} bytes")
                body = _read_at(src, pos + _PREFIX.size, length)
                try:
                    records = list(_messages_in(op, body))
                except DamagedChunkError:  # reported when its messages are read
                    records = []
                for rec in records:
                    _keep_definition(ix, rec)
                if not missing():
                    return
            pos += _PREFIX.size + length

    def _index_by_scan(self, idx: int, file: Path, src: BinaryIO, damaged: str) -> _FileIndex:
        size = file.stat().st_size
        ix = _FileIndex({}, {}, {}, 0, 0, "")
        start_ns, end_ns = 2**63 - 1, 0
        loose: list[tuple[int, int, int, int]] = []  # offset, length, time, channel
        scan = _RecordScan(file, src)
        bad_chunks: list[tuple[int, _Damage]] = []
        last_chunk = -1
        for pos, op, length, records, damage in scan:
            if damage is not None or op == OP_MESSAGE_INDEX:
                last_chunk = _track_damage(bad_chunks, last_chunk, pos, damage, records)
                continue
            if op == OP_CHUNK:
                last_chunk = pos
            times: list[int] = []
            chans: set[int] = set()
            for rec in records:
                _keep_definition(ix, rec)
                if isinstance(rec, Message):
                    ix.counts[rec.channel_id] = ix.counts.get(rec.channel_id, 0) + 1
                    times.append(rec.log_time)
                    chans.add(rec.channel_id)
            if times:
                start_ns, end_ns = min(start_ns, *times), max(end_ns, *times)
                self._add_segment(Segment(idx, pos, length, min(times), frozenset(chans),
                                          chunk=op == OP_CHUNK), op, loose)
        self._add_loose(idx, loose)
        orphans = _orphans(ix)
        n_msgs = sum(ix.counts.values())
        lost = size - scan.end if not scan.complete else 0
        if lost > 0 and n_msgs == 0:
            raise TruncatedRecordingError(
                f"{self.path}: {file.name} is truncated or damaged ({damaged or 'no index'});"
                f" no complete message could be recovered from its {size} bytes"
                + orphan_note(orphans, "channels"))
        if lost > 0:
            self.warn(f"truncated: {file.name}: the last {lost} bytes "
                      f"({100 * lost / max(size, 1):.1f} % of {size}) could not be read; "
                      f"{n_msgs} messages recovered")
        elif damaged:
            every = "" if bad_chunks or orphans else "all "
            self.warn(f"truncated: {file.name}: its summary section is cut off or damaged "
                      f"({damaged}); {every}{n_msgs} messages were read by scanning")
        if n_msgs:
            ix.start_ns, ix.end_ns = start_ns, end_ns
        self._lose_scanned(file, ix, bad_chunks, ix.start_ns if n_msgs else None)
        self._lose_orphans(file, orphans, bool(bad_chunks))
        try:
            src.seek(0)
            ix.profile = make_reader(src).get_header().profile
        except Exception:  # the header is a hint only
            ix.profile = ""
        return ix

    def _lose_orphans(self, file: Path, orphans: dict[int, int], damaged_chunks: bool
                      ) -> None:
        """Messages on channels the scan found no definition of (it was in a damaged
        chunk, or the file lacks it): warned about and counted as damaged (one: their
        topics are unknown)."""
        if not orphans:
            return
        where = DEFINITIONS_LOST if damaged_chunks else "that the file never defines"
        self.lose(f"damaged: {file.name}: {sum(orphans.values())} messages on channels "
                  f"{', '.join(map(str, sorted(orphans)))} {where} were skipped (their "
                  "topics are unknown)", None, listed=False)

    def _lose_scanned(self, file: Path, ix: _FileIndex, bad_chunks: list[tuple[int, _Damage]],
                      origin_ns: int | None) -> None:
        """Chunks the scan stepped over: warned about, their messages (known from the
        message indexes after them) counted, never in ``ix.counts``."""
        for pos, bad in bad_chunks:
            counts: dict[str, int] | None = None
            if bad.counts:
                counts = {}
                for cid, n in bad.counts.items():
                    chan = ix.channels.get(cid)
                    topic = chan.topic if chan is not None else f"channel {cid}"
                    counts[topic] = counts.get(topic, 0) + n
            self.lose(_chunk_warning(file, pos, bad.reason, times=bad.times, counts=counts,
                                     origin_ns=origin_ns), counts, listed=False)

    def _lose_chunk(self, seg: Segment, body: bytes, err: Exception,
                    wanted: set[tuple[int, int]], src: BinaryIO) -> None:
        """A chunk found damaged while reading: warn, and count its messages of the topics
        read (from its message index records; unknown without them)."""
        ci = seg.index
        times = ((ci.message_start_time, ci.message_end_time) if ci is not None
                 else _chunk_times(body[_PREFIX.size :]))
        counts: dict[str, int] | None = None
        if ci is not None and ci.message_index_offsets:
            try:
                per_channel = _index_counts(src, ci)
            except Exception:  # the message indexes are damaged too: count unknown
                per_channel = None
            if per_channel is not None:
                counts = {}
                for cid, n in per_channel.items():
                    topic = self._topic_of.get((seg.file_idx, cid), f"channel {cid}")
                    counts[topic] = counts.get(topic, 0) + n
        reason = str(err) if isinstance(err, DamagedChunkError) else \
            f"does not parse ({describe(err)})"
        text = _chunk_warning(self._files[seg.file_idx], seg.offset, reason, times=times,
                              counts=counts, origin_ns=self._start_ns)
        wanted_topics = {self._topic_of[k] for k in wanted if k[0] == seg.file_idx}
        self.lose(text, None if counts is None else
                  {t: n for t, n in counts.items() if t in wanted_topics}, listed=True)

    def _add_segment(self, seg: Segment, op: int, loose: list[tuple[int, int, int, int]]
                     ) -> None:
        if op == OP_CHUNK:
            self._segments.append(seg)
        else:
            loose.append((seg.offset, seg.length, seg.start_ns, next(iter(seg.channels or ()))))

    def _add_loose(self, idx: int, loose: list[tuple[int, int, int, int]]) -> None:
        """Group consecutive top-level messages into segments of bounded size."""
        for k in range(0, len(loose), _SEGMENT_MSGS):
            group = loose[k : k + _SEGMENT_MSGS]
            first, last = group[0], group[-1]
            self._segments.append(Segment(
                idx, first[0], last[0] + last[1] - first[0], min(g[2] for g in group),
                frozenset(g[3] for g in group)))

    def _build_specs(self, indexes: list[_FileIndex]) -> None:
        counts: dict[str, int] = {}
        for i, ix in enumerate(indexes):
            for cid, chan in ix.channels.items():
                self._topic_of[(i, cid)] = chan.topic
                counts[chan.topic] = counts.get(chan.topic, 0) + ix.counts.get(cid, 0)
                if chan.topic in self._specs:
                    continue
                schema = ix.schemas.get(chan.schema_id) if chan.schema_id else None
                name = schema.name if schema is not None else ""
                schema_encoding = schema.encoding if schema is not None else ""
                # ROS type names are normalised as pkg/msg/Name; others (protobuf's
                # "foxglove.Log", a JSON schema's title) are kept as the file states them.
                ros = chan.message_encoding in (ENC_ROS1, ENC_CDR) \
                    or schema_encoding in ROS_SCHEMA_ENCODINGS
                text = schema.data.decode("utf-8", "replace") if schema and ros else ""
                fmt = "idl" if schema_encoding == "ros2idl" else "msg"
                self._specs[chan.topic] = TopicSpec(
                    msgtype=normalize_msgtype(name) if name and ros else name,
                    msg_count=0, definition=Definition(text, fmt) if text else None,
                    encoding=chan.message_encoding, schema_encoding=schema_encoding,
                )
        for topic, n in counts.items():
            self._specs[topic] = self._specs[topic]._replace(msg_count=n)
        used = [ix for ix in indexes if sum(ix.counts.values())]
        self._start_ns = min((ix.start_ns for ix in used), default=0)
        self._end_ns = max((ix.end_ns for ix in used), default=0)

    # -- reading ------------------------------------------------------------------------
    def _raw(self, topics: Collection[str]) -> Iterator[RawMessage]:
        wanted = {key for key, topic in self._topic_of.items() if topic in topics}
        segments = [(s.start_ns, s) for s in self._segments
                    if s.channels is None
                    or any((s.file_idx, c) in wanted for c in s.channels)]
        handles = [f.open("rb") for f in self._files]
        unpack = self._decompress
        try:

            def load(seg: Segment) -> Iterator[tuple[int, RawMessage]]:
                src = handles[seg.file_idx]
                src.seek(seg.offset)
                data = src.read(seg.length)
                try:
                    records = [rec for op, body in _records(data)
                               for rec in _messages_in(op, body)]
                except PaadError:
                    raise
                except Exception as err:
                    if not seg.chunk or "is not supported" in str(err):
                        raise
                    self._lose_chunk(seg, data, err, wanted, src)
                    return
                for rec in records:
                    if not isinstance(rec, Message):
                        continue
                    if rec.log_time < seg.start_ns:  # merging in order relies on it
                        raise ValueError(f"a message at {rec.log_time} ns lies before "
                                         f"its chunk's indexed start {seg.start_ns} ns")
                    if (seg.file_idx, rec.channel_id) in wanted:
                        topic = self._topic_of[(seg.file_idx, rec.channel_id)]
                        data = rec.data if unpack is None else unpack(rec.data)
                        yield rec.log_time, RawMessage(topic, rec.log_time, data)

            for _, item in merge_chunks(segments, load):
                yield item
        finally:
            for handle in handles:
                handle.close()
