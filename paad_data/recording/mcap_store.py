"""MCAP files (standalone, or the storage files of a ROS2 bag folder).

Reads chunks by their summary index when it is intact, else by a linear scan that stops at
the first incomplete record (a truncated file). Messages are decoded with rosbags, which
gives numpy arrays; ROS1-encoded MCAP (which rosbags' AnyReader refuses) is decoded with
``deserialize_ros1`` from the schema text the file carries.
"""

from __future__ import annotations

import io
import logging
import struct
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import lz4.frame  # type: ignore[import-untyped]
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.summary import Summary

from paad_data.errors import TruncatedRecordingError
from paad_data.recording.base import RawMessage
from paad_data.recording.merge import merge_chunks
from paad_data.recording.reader import RecordingReader, TopicSpec, describe
from paad_data.recording.types import ENC_CDR, ENC_ROS1, Definition, normalize_msgtype

log = logging.getLogger(__name__)

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END, OP_FOOTER = 3, 4, 5, 6, 0x0F, 2
_PREFIX = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MAX_CHUNK = 1 << 31  # a (decompressed) chunk larger than this is damage, not data
_SEGMENT_MSGS = 2000  # loose top-level messages are read in groups of this many


class _NoIndexError(ValueError):
    """A file written without a summary index (legitimate, not damage)."""


@dataclass
class Segment:
    """A byte range of one file holding messages: one chunk, or loose messages."""

    file_idx: int
    offset: int
    length: int
    start_ns: int
    channels: frozenset[int] | None  # None: not indexed, may hold any channel


@dataclass
class _FileIndex:
    channels: dict[int, Channel]
    schemas: dict[int, Schema]
    counts: dict[int, int]
    start_ns: int
    end_ns: int
    profile: str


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
    if chunk.uncompressed_size > _MAX_CHUNK:
        raise ValueError(f"chunk claims {chunk.uncompressed_size} bytes")
    if chunk.compression == "zstd":
        data = bytes(zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size))
    elif chunk.compression == "lz4":
        data = bytes(lz4.frame.decompress(chunk.data))
    elif not chunk.compression:
        data = chunk.data
    else:
        raise ValueError(f"chunk compression {chunk.compression!r} is not supported")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk does not decompress to its stated size")
    return data


def _chunk_records(body: bytes) -> Iterator[object]:
    """A chunk's records; messages are parsed here directly (mcap's stream parser is the
    slowest part of reading otherwise), other records with mcap's classes."""
    data = _decompress(Chunk.read(ReadDataStream(io.BytesIO(body))))
    for op, rec in _records(data):
        if op == OP_MESSAGE:
            if len(rec) < _MSG_HEAD.size:
                raise ValueError("message record too short")
            channel_id, sequence, log_time, publish_time = _MSG_HEAD.unpack_from(rec)
            yield Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                          publish_time=publish_time, data=rec[_MSG_HEAD.size :])
        elif op in (OP_SCHEMA, OP_CHANNEL):
            yield from _messages_in(op, rec)


class _RecordScan:
    """Top-level records of a file from its start; stops at the first incomplete one.

    Yields ``(offset, length, records inside)``; afterwards ``end`` is the byte after the
    last complete record and ``complete`` says whether the data section ended cleanly.
    """

    def __init__(self, file: Path, src: BinaryIO) -> None:
        self._file, self._src = file, src
        self.end = len(MAGIC)
        self.complete = False

    def __iter__(self) -> Iterator[tuple[int, int, int, Sequence[object]]]:
        self._src.seek(self.end)
        while True:
            head = self._src.read(_PREFIX.size)
            if len(head) < _PREFIX.size:
                return
            op, length = _PREFIX.unpack(head)
            body = self._src.read(length) if length <= _MAX_CHUNK else b""
            if len(body) < length:
                return
            try:
                records: Sequence[object] = list(_messages_in(op, body))
            except Exception as err:  # a damaged record ends what can be read
                log.info("%s: scan stopped at byte %d: %s", self._file, self.end, err)
                return
            pos, self.end = self.end, self.end + _PREFIX.size + length
            if op in (OP_DATA_END, OP_FOOTER):
                self.complete = True
                return
            yield pos, op, _PREFIX.size + length, records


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
    the reader yield other counts than it listed, so such a summary is not used.
    """
    stats = summary.statistics
    if stats is None:
        raise ValueError("no statistics")
    if sum(stats.channel_message_counts.values()) != stats.message_count:
        raise ValueError("per-channel message counts do not add up to the message count")
    if not stats.channel_message_counts.keys() <= summary.channels.keys():
        raise ValueError("message counts name channels the summary does not hold")
    if stats.chunk_count != len(summary.chunk_indexes):
        raise ValueError(f"{stats.chunk_count} chunks counted but "
                         f"{len(summary.chunk_indexes)} indexed")
    for ci in summary.chunk_indexes:
        if ci.chunk_start_offset + ci.chunk_length > size:
            raise ValueError("chunk index points past the end of the file")
        if not ci.message_index_offsets.keys() <= summary.channels.keys():
            raise ValueError("chunk index names channels the summary does not hold")
        holds_messages = ci.message_end_time or ci.message_index_offsets
        if holds_messages and not (stats.message_start_time <= ci.message_start_time
                                   <= ci.message_end_time <= stats.message_end_time):
            raise ValueError("chunk index times lie outside the recording's")


class McapStore(RecordingReader):
    """One or several MCAP files read as one recording (a split ROS2 bag)."""

    def __init__(self, path: Path, files: Sequence[Path], msg_dirs: Sequence[Path] = (),
                 format_name: str | None = None) -> None:
        super().__init__(path, msg_dirs)
        self._files = list(files)
        self._segments: list[Segment] = []
        self._topic_of: dict[tuple[int, int], str] = {}
        indexes = [self._index_file(i, f) for i, f in enumerate(self._files)]
        self._build_specs(indexes)
        profiles = {ix.profile for ix in indexes}
        if format_name is None:
            encodings = {s.encoding for s in self._specs.values()}
            ros1 = "ros1" in profiles or (ENC_ROS1 in encodings and ENC_CDR not in encodings)
            format_name = "mcap-ros1" if ros1 else "mcap-ros2"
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
                log.info("%s: %s; scanning", file, err)
            except Exception as err:  # damaged summary: scan the records instead
                log.info("%s: damaged summary (%s); scanning", file, err)
                damaged = describe(err)
            src.seek(0)
            return self._index_by_scan(idx, file, src, damaged)

    def _index_from_summary(self, idx: int, src: BinaryIO) -> _FileIndex:
        reader = make_reader(src)
        profile = reader.get_header().profile
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes or summary.statistics is None:
            raise _NoIndexError("no summary with chunk indexes and statistics")
        stats = summary.statistics
        if stats.message_count and not stats.channel_message_counts:
            raise _NoIndexError("no per-channel message counts in the summary")
        check_summary(summary, src.seek(0, io.SEEK_END))
        # Only a summary that passed every check adds segments: a damaged one must leave
        # nothing behind for the scan that replaces it.
        self._segments.extend(
            Segment(idx, ci.chunk_start_offset, ci.chunk_length, ci.message_start_time,
                    frozenset(ci.message_index_offsets) or None)
            for ci in summary.chunk_indexes)
        return _FileIndex(dict(summary.channels), dict(summary.schemas),
                          dict(stats.channel_message_counts), stats.message_start_time,
                          stats.message_end_time, profile)

    def _index_by_scan(self, idx: int, file: Path, src: BinaryIO, damaged: str) -> _FileIndex:
        size = file.stat().st_size
        ix = _FileIndex({}, {}, {}, 0, 0, "")
        start_ns, end_ns = 2**63 - 1, 0
        loose: list[tuple[int, int, int, int]] = []  # offset, length, time, channel
        scan = _RecordScan(file, src)
        for pos, op, length, records in scan:
            times: list[int] = []
            chans: set[int] = set()
            for rec in records:
                if isinstance(rec, Schema):
                    ix.schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Channel):
                    ix.channels.setdefault(rec.id, rec)
                elif isinstance(rec, Message):
                    ix.counts[rec.channel_id] = ix.counts.get(rec.channel_id, 0) + 1
                    times.append(rec.log_time)
                    chans.add(rec.channel_id)
            if times:
                start_ns, end_ns = min(start_ns, *times), max(end_ns, *times)
                self._add_segment(Segment(idx, pos, length, min(times), frozenset(chans)),
                                  op, loose)
        self._add_loose(idx, loose)
        n_msgs = sum(ix.counts.values())
        lost = size - scan.end if not scan.complete else 0
        if lost > 0 and n_msgs == 0:
            raise TruncatedRecordingError(
                f"{self.path}: {file.name} is truncated or damaged ({damaged or 'no index'});"
                f" no complete message could be recovered from its {size} bytes")
        if lost > 0:
            self.warn(f"truncated: {file.name}: the last {lost} bytes "
                      f"({100 * lost / max(size, 1):.1f} % of {size}) could not be read; "
                      f"{n_msgs} messages recovered")
        elif damaged:
            self.warn(f"truncated: {file.name}: its summary section is cut off or damaged "
                      f"({damaged}); all {n_msgs} messages were read by scanning")
        if n_msgs:
            ix.start_ns, ix.end_ns = start_ns, end_ns
        try:
            src.seek(0)
            ix.profile = make_reader(src).get_header().profile
        except Exception:  # the header is a hint only
            ix.profile = ""
        return ix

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
                schema = ix.schemas.get(chan.schema_id)
                text = schema.data.decode("utf-8", "replace") if schema else ""
                fmt = "idl" if schema is not None and schema.encoding == "ros2idl" else "msg"
                name = schema.name if schema is not None else ""
                self._specs[chan.topic] = TopicSpec(
                    msgtype=normalize_msgtype(name) if name else "",
                    msg_count=0, definition=Definition(text, fmt) if text else None,
                    encoding=chan.message_encoding,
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
        try:

            def load(seg: Segment) -> Iterator[tuple[int, RawMessage]]:
                src = handles[seg.file_idx]
                src.seek(seg.offset)
                for op, body in _records(src.read(seg.length)):
                    for rec in _messages_in(op, body):
                        if not isinstance(rec, Message):
                            continue
                        if rec.log_time < seg.start_ns:  # merging in order relies on it
                            raise ValueError(f"a message at {rec.log_time} ns lies before "
                                             f"its chunk's indexed start {seg.start_ns} ns")
                        if (seg.file_idx, rec.channel_id) in wanted:
                            topic = self._topic_of[(seg.file_idx, rec.channel_id)]
                            yield rec.log_time, RawMessage(topic, rec.log_time, rec.data)

            for _, item in merge_chunks(segments, load):
                yield item
        finally:
            for handle in handles:
                handle.close()
