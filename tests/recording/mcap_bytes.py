"""MCAP files built byte by byte, for layouts that mcap's own writer cannot make: records
with extra trailing bytes (which the specification says readers must skip), schemaless
channels (schema id 0), definitions at the top level of a chunked file, summaries that
hold only some of their groups.

Only what these tests need: uncompressed or zstd chunks, no CRCs (0 means "not given").
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import zstandard

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = range(1, 9)
ATTACHMENT, ATTACHMENT_INDEX, STATISTICS, METADATA, METADATA_INDEX = 9, 10, 11, 12, 13
SUMMARY_OFFSET, DATA_END = 14, 15


def _str(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def _map(items: bytes) -> bytes:
    return struct.pack("<I", len(items)) + items


def record(op: int, body: bytes, pad: int = 0) -> bytes:
    """One record: opcode, length, body, and ``pad`` trailing bytes a reader must skip."""
    body += b"\xa5" * pad
    return struct.pack("<BQ", op, len(body)) + body


def header(profile: str, library: str = "paad-data byte tests") -> bytes:
    return _str(profile) + _str(library)


def schema(sid: int, name: str, encoding: str, data: bytes) -> bytes:
    return struct.pack("<H", sid) + _str(name) + _str(encoding) + \
        struct.pack("<I", len(data)) + data


def channel(cid: int, sid: int, topic: str, encoding: str) -> bytes:
    meta = _str("origin") + _str("bytes")
    return struct.pack("<HH", cid, sid) + _str(topic) + _str(encoding) + _map(meta)


def message(cid: int, seq: int, log_ns: int, data: bytes) -> bytes:
    return struct.pack("<HIQQ", cid, seq, log_ns, log_ns) + data


@dataclass
class Spec:
    """What to write. ``messages`` are ``(channel id, log time ns, data)``; ``schemas``
    ``(id, name, encoding, data)``; ``channels`` ``(id, schema id, topic, encoding)``."""

    schemas: list[tuple[int, str, str, bytes]]
    channels: list[tuple[int, int, str, str]]
    messages: list[tuple[int, int, bytes]]
    profile: str = "ros2"
    pad: int = 0  # trailing bytes after every record that may have them
    per_chunk: int = 5  # messages per chunk; 0: no chunks (top-level messages)
    zstd: bool = True
    definitions_in_chunks: bool = True  # else top-level, before the first chunk
    message_indexes: bool = True
    summary_schemas: bool = True
    summary_channels: bool = True
    statistics: bool = True
    chunk_indexes: bool = True
    summary_offsets: bool = True
    attachment: bool = True
    metadata: bool = True


def build(spec: Spec) -> bytes:
    """The bytes of an MCAP file laid out as ``spec`` says."""
    pad = spec.pad
    out = bytearray(MAGIC + record(HEADER, header(spec.profile), pad))
    defs = [record(SCHEMA, schema(*s), pad) for s in spec.schemas] + \
        [record(CHANNEL, channel(*c), pad) for c in spec.channels]
    chunk_indexes: list[bytes] = []
    counts: dict[int, int] = {}
    for cid, _, _ in spec.messages:
        counts[cid] = counts.get(cid, 0) + 1
    if not spec.per_chunk or not spec.definitions_in_chunks:
        out += b"".join(defs)
    if spec.attachment:
        body = struct.pack("<QQ", 5, 5) + _str("notes.txt") + _str("text/plain") + \
            struct.pack("<Q", 11) + b"hello world" + struct.pack("<I", 0)
        out += record(ATTACHMENT, body, pad)
    if not spec.per_chunk:
        for seq, (cid, log_ns, data) in enumerate(spec.messages):
            out += record(MESSAGE, message(cid, seq, log_ns, data))
    else:
        for first in range(0, len(spec.messages), spec.per_chunk):
            group = spec.messages[first : first + spec.per_chunk]
            inner = bytearray(b"".join(defs) if first == 0 and spec.definitions_in_chunks
                              else b"")
            entries: dict[int, list[tuple[int, int]]] = {}
            for seq, (cid, log_ns, data) in enumerate(group, first):
                entries.setdefault(cid, []).append((log_ns, len(inner)))
                inner += record(MESSAGE, message(cid, seq, log_ns, data))
            stored = zstandard.compress(bytes(inner)) if spec.zstd else bytes(inner)
            t0, t1 = min(m[1] for m in group), max(m[1] for m in group)
            body = struct.pack("<QQQI", t0, t1, len(inner), 0) + \
                _str("zstd" if spec.zstd else "") + struct.pack("<Q", len(stored)) + stored
            chunk_at = len(out)
            out += record(CHUNK, body, pad)
            chunk_len = len(out) - chunk_at
            index_at = len(out)
            offsets = b""
            if spec.message_indexes:
                for cid, items in sorted(entries.items()):
                    offsets += struct.pack("<HQ", cid, len(out))
                    recs = b"".join(struct.pack("<QQ", t, o) for t, o in items)
                    out += record(MESSAGE_INDEX, struct.pack("<HI", cid, len(recs)) + recs, pad)
            chunk_indexes.append(record(CHUNK_INDEX, struct.pack(
                "<QQQQ", t0, t1, chunk_at, chunk_len) + _map(offsets) + struct.pack(
                "<Q", len(out) - index_at) + _str("zstd" if spec.zstd else "") +
                struct.pack("<QQ", len(stored), len(inner)), pad))
    if spec.metadata:
        out += record(METADATA, _str("robot") + _map(_str("name") + _str("terrasentia")), pad)
    out += record(DATA_END, struct.pack("<I", 0), pad)
    summary_start = len(out)
    groups: list[tuple[int, bytes]] = []
    if spec.summary_schemas:
        groups.append((SCHEMA, b"".join(record(SCHEMA, schema(*s), pad) for s in spec.schemas)))
    if spec.summary_channels:
        groups.append((CHANNEL, b"".join(record(CHANNEL, channel(*c), pad)
                                         for c in spec.channels)))
    if spec.statistics:
        times = [m[1] for m in spec.messages] or [0]
        per = b"".join(struct.pack("<HQ", c, n) for c, n in sorted(counts.items()))
        body = struct.pack("<QHIIIIQQ", len(spec.messages), len(spec.schemas),
                           len(spec.channels), int(spec.attachment), int(spec.metadata),
                           len(chunk_indexes), min(times), max(times)) + _map(per)
        groups.append((STATISTICS, record(STATISTICS, body, pad)))
    if spec.chunk_indexes and chunk_indexes:
        groups.append((CHUNK_INDEX, b"".join(chunk_indexes)))
    offsets_at = 0
    group_records: list[bytes] = []
    for op, data in groups:
        group_records.append(record(SUMMARY_OFFSET, struct.pack(
            "<BQQ", op, len(out), len(data)), pad))
        out += data
    if spec.summary_offsets and groups:
        offsets_at = len(out)
        out += b"".join(group_records)
    if len(out) == summary_start:  # no summary at all
        summary_start = 0
    out += record(FOOTER, struct.pack("<QQI", summary_start, offsets_at, 0))
    return bytes(out + MAGIC)
