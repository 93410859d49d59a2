"""A linear scan of a ROS1 bag's records, for bags whose index is missing or cut off.

rosbags reads a bag through its index at the end of the file; a bag truncated by a dead
battery, or never closed, has none. This walks the records from the start instead and
stops at the first one that is incomplete, so what was written before it can be read.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import BinaryIO

import lz4.frame  # type: ignore[import-untyped]

ROS1_MAGIC = b"#ROSBAG V2.0\n"
OP_MSGDATA = 0x02
OP_BAGHEADER = 0x03
OP_CHUNK = 0x05
OP_CONNECTION = 0x07
_U32 = struct.Struct("<I")
_MAX_HEADER = 1 << 24  # a record header longer than this is damage, not data

DECOMPRESS: dict[str, Callable[[bytes], bytes]] = {
    "none": lambda data: data,
    "bz2": bz2.decompress,
    "lz4": lz4.frame.decompress,
}


class ScanError(ValueError):
    """A record that cannot be parsed."""


def parse_header(buf: bytes) -> dict[str, bytes]:
    """A record header: a sequence of length-prefixed ``name=value`` fields."""
    fields: dict[str, bytes] = {}
    pos = 0
    while pos < len(buf):
        if pos + 4 > len(buf):
            raise ScanError("header field length cut off")
        (size,) = _U32.unpack_from(buf, pos)
        pos += 4
        if pos + size > len(buf):
            raise ScanError("header field longer than its header")
        name, sep, value = buf[pos : pos + size].partition(b"=")
        if not sep:
            raise ScanError("header field without '='")
        fields[name.decode("latin-1")] = value
        pos += size
    return fields


def field_u32(fields: dict[str, bytes], name: str) -> int:
    """An unsigned 32-bit header field."""
    value = fields.get(name)
    if value is None or len(value) != 4:
        raise ScanError(f"header field {name!r} missing or malformed")
    return int(_U32.unpack(value)[0])


def field_time(fields: dict[str, bytes], name: str) -> int:
    """A ROS time header field (sec, nsec) as int nanoseconds."""
    value = fields.get(name)
    if value is None or len(value) != 8:
        raise ScanError(f"header field {name!r} missing or malformed")
    sec, nsec = struct.unpack("<II", value)
    return int(sec) * 1_000_000_000 + int(nsec)


def read_record(src: BinaryIO) -> tuple[dict[str, bytes], bytes] | None:
    """The next (header, data) record, or None at a clean end of file."""
    head = src.read(4)
    if not head:
        return None
    if len(head) < 4:
        raise ScanError("record cut off")
    (hlen,) = _U32.unpack(head)
    if hlen > _MAX_HEADER:
        raise ScanError("record header length is implausible")
    hbuf = src.read(hlen)
    dlen_b = src.read(4)
    if len(hbuf) < hlen or len(dlen_b) < 4:
        raise ScanError("record cut off")
    (dlen,) = _U32.unpack(dlen_b)
    data = src.read(dlen)
    if len(data) < dlen:
        raise ScanError("record data cut off")
    return parse_header(hbuf), data


def iter_records(buf: bytes) -> Iterator[tuple[int, dict[str, bytes], bytes]]:
    """Records inside a decompressed chunk, with their offsets; stops at a cut-off one."""
    pos = 0
    while pos + 8 <= len(buf):
        (hlen,) = _U32.unpack_from(buf, pos)
        hend = pos + 4 + hlen
        if hend + 4 > len(buf):
            return
        (dlen,) = _U32.unpack_from(buf, hend)
        dend = hend + 4 + dlen
        if dend > len(buf):
            return
        yield pos, parse_header(buf[pos + 4 : hend]), buf[hend + 4 : dend]
        pos = dend


@dataclass
class Connection:
    """A topic's connection record: the type and the definition text it carries."""

    conn_id: int
    topic: str
    msgtype: str
    definition: str


@dataclass
class ChunkEntry:
    """A complete chunk found by the scan, with what it holds."""

    data_pos: int
    data_size: int
    compression: str
    start_ns: int
    end_ns: int
    counts: dict[int, int] = field(default_factory=dict)


def parse_connection(fields: dict[str, bytes], data: bytes) -> Connection:
    """A connection record: ``conn`` and ``topic`` in its header, the type in its data."""
    inner = parse_header(data)
    return Connection(
        conn_id=field_u32(fields, "conn"),
        topic=fields.get("topic", b"").decode("utf-8", "replace"),
        msgtype=inner.get("type", b"").decode("utf-8", "replace"),
        definition=inner.get("message_definition", b"").decode("utf-8", "replace"),
    )


def chunk_messages(buf: bytes, conns: dict[int, Connection]) -> Iterator[tuple[int, int, bytes]]:
    """``(time_ns, conn_id, data)`` of every message in a decompressed chunk."""
    for _, fields, data in iter_records(buf):
        op = fields.get("op", b"")
        if op == bytes([OP_CONNECTION]):
            conn = parse_connection(fields, data)
            conns.setdefault(conn.conn_id, conn)
        elif op == bytes([OP_MSGDATA]):
            yield field_time(fields, "time"), field_u32(fields, "conn"), data


def message_at(chunk: memoryview, offset: int, conn_id: int) -> memoryview:
    """The data of the message record at ``offset`` of a decompressed chunk (connection
    records before it skipped, as an index entry may point at them), checked to belong
    to connection ``conn_id``: a view of the chunk's bytes."""
    pos = offset
    end = len(chunk)
    while True:
        if pos + 4 > end:
            raise ScanError(f"chunk offset {pos}: record cut off")
        (hlen,) = _U32.unpack_from(chunk, pos)
        hend = pos + 4 + hlen
        if hend + 4 > end:
            raise ScanError(f"chunk offset {pos}: record header cut off")
        (dlen,) = _U32.unpack_from(chunk, hend)
        dend = hend + 4 + dlen
        if dend > end:
            raise ScanError(f"chunk offset {pos}: record data cut off")
        op, conn = _op_and_conn(bytes(chunk[pos + 4 : hend]), pos)
        if op == _OP_MSGDATA:
            if conn != conn_id:
                raise ScanError(f"chunk offset {pos}: the index names another connection")
            return chunk[hend + 4 : dend]
        if op != _OP_CONNECTION:
            raise ScanError(f"chunk offset {pos}: expected message data, found op {op!r}")
        pos = dend


_OP_MSGDATA = bytes([OP_MSGDATA])
_OP_CONNECTION = bytes([OP_CONNECTION])


def _op_and_conn(header: bytes, at: int) -> tuple[bytes, int]:
    """A record header's ``op`` and ``conn`` fields (conn -1 if absent): ``parse_header``
    for the two fields that reading a message needs, without building a dict."""
    op, conn = b"", -1
    pos, n = 0, len(header)
    while pos < n:
        if pos + 4 > n:
            raise ScanError(f"chunk offset {at}: header field length cut off")
        (size,) = _U32.unpack_from(header, pos)
        start = pos + 4
        pos = start + size
        if pos > n:
            raise ScanError(f"chunk offset {at}: header field longer than its header")
        if header.startswith(b"op=", start):
            op = header[start + 3 : pos]
        elif header.startswith(b"conn=", start):
            if size != 9:
                raise ScanError(f"chunk offset {at}: header field 'conn' malformed")
            (conn,) = _U32.unpack_from(header, start + 5)
    return op, conn
