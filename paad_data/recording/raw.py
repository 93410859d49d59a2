"""Fields read straight from a message's serialised bytes, without deserialising it.

Deserialising every message of a recording costs several times more than reading it;
most messages only need their header stamp, and a few fixed-layout fields decide whether
a message is usable. Every reader here is sound, not complete: it returns None unless
the bytes are laid out exactly as rosbags would deserialise them (lengths in bounds,
strings valid UTF-8, no trailing bytes), so the caller falls back to ``decode``.

Layouts: ROS1 is packed little-endian. CDR has a 4-byte encapsulation header (0x0000
big-endian, 0x0001 little-endian), then fields aligned to their size relative to the
byte after that header; strings carry their NUL terminator in their length.
"""

from __future__ import annotations

import struct
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from paad_data.recording.base import RawMessage
from paad_data.recording.types import ENC_CDR, ENC_ROS1

_LE = struct.Struct("<iI")
_BE = struct.Struct(">iI")
_U32 = (struct.Struct(">I"), struct.Struct("<I"))
_F32 = (struct.Struct(">f"), struct.Struct("<f"))
_CDR_BASE = 4  # CDR alignment counts from the byte after the encapsulation header
_POSE_BYTES = 56  # geometry_msgs/Pose: position xyz + orientation xyzw, float64 each
_SCAN_FLOATS = 7  # LaserScan: angle_min .. range_max, before the ranges


class Layout(NamedTuple):
    """How to read one message's bytes: little-endian or not, and CDR or ROS1."""

    little: bool
    cdr: bool


_ROS1 = Layout(little=True, cdr=False)
_CDR_LE = Layout(little=True, cdr=True)
_CDR_BE = Layout(little=False, cdr=True)


def layout(raw: RawMessage) -> Layout | None:
    """The byte layout of ``raw``, or None for an unknown encoding or CDR header."""
    if raw.encoding == ENC_ROS1:
        return _ROS1
    data = raw.data
    if raw.encoding == ENC_CDR and len(data) >= _CDR_BASE and data[0] == 0:
        return _CDR_LE if data[1] == 1 else _CDR_BE if data[1] == 0 else None
    return None


def raw_header_stamp_ns(raw: RawMessage) -> int | None:
    """``header.stamp`` in int ns read from the bytes; None if the type has no standard
    header or the bytes are too short. Seconds are int32, as rosbags decodes them."""
    if not raw.header:
        return None
    lay = layout(raw)
    data = raw.data
    if lay is None or len(data) < 12:
        return None
    # ROS1: seq uint32 at 0, stamp at 4; CDR: encapsulation at 0, stamp at 4.
    sec, nsec = (_LE if lay.little else _BE).unpack_from(data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def _align(pos: int, size: int, lay: Layout) -> int:
    if not lay.cdr:
        return pos
    return _CDR_BASE + ((pos - _CDR_BASE + size - 1) & -size)


def _u32(data: bytes | memoryview, pos: int, lay: Layout) -> int | None:
    if pos + 4 > len(data):
        return None
    return int(_U32[lay.little].unpack_from(data, pos)[0])


def _string_end(data: bytes | memoryview, pos: int, lay: Layout) -> int | None:
    """The offset after a length-prefixed string at ``pos`` (aligned), if it is valid."""
    pos = _align(pos, 4, lay)
    size = _u32(data, pos, lay)
    if size is None:
        return None
    end = pos + 4 + size
    if end > len(data):
        return None
    text_end = end
    if lay.cdr:
        if size < 1 or data[end - 1] != 0:
            return None
        text_end = end - 1
    try:
        bytes(data[pos + 4 : text_end]).decode()
    except UnicodeDecodeError:
        return None
    return end


def _header_end(raw: RawMessage, lay: Layout) -> int | None:
    """The offset after the standard header (stamp, frame_id; ROS1 also seq)."""
    if not raw.header or len(raw.data) < 12:
        return None
    return _string_end(raw.data, 12, lay)


def _fits(end: int, data: bytes | memoryview, lay: Layout) -> bool:
    """Whether a message ending at ``end`` uses its bytes as rosbags requires (ROS1:
    exactly; CDR: up to 3 bytes of final padding)."""
    if lay.cdr:
        return len(data) - 3 <= end <= len(data)
    return end == len(data)


def _array(data: bytes | memoryview, pos: int, count: int, kind: str, lay: Layout
           ) -> npt.NDArray[Any]:
    dtype = np.dtype(kind).newbyteorder("<" if lay.little else ">")
    return np.frombuffer(data, dtype=dtype, count=count, offset=pos)


class ScanView(NamedTuple):
    """What extraction reads of a LaserScan: its ranges (a view of the bytes)."""

    ranges: npt.NDArray[np.floating]
    range_max: float


def raw_laser_scan(raw: RawMessage) -> ScanView | None:
    """A ``sensor_msgs/LaserScan``'s ranges and range_max, or None (decode instead)."""
    lay = layout(raw)
    if lay is None:
        return None
    data = raw.data
    pos = _header_end(raw, lay)
    if pos is None:
        return None
    pos = _align(pos, 4, lay)
    if pos + 4 * _SCAN_FLOATS + 4 > len(data):
        return None
    range_max = float(_F32[lay.little].unpack_from(data, pos + 4 * (_SCAN_FLOATS - 1))[0])
    pos += 4 * _SCAN_FLOATS
    n_ranges = _u32(data, pos, lay)
    if n_ranges is None or pos + 4 + 4 * n_ranges + 4 > len(data):
        return None
    ranges_at = pos + 4
    pos = ranges_at + 4 * n_ranges
    n_intensities = _u32(data, pos, lay)
    if n_intensities is None or not _fits(pos + 4 + 4 * n_intensities, data, lay):
        return None
    return ScanView(_array(data, ranges_at, n_ranges, "f4", lay), range_max)


def raw_pose_array_xy(raw: RawMessage, n_first: int) -> tuple[int, npt.NDArray[np.float64]] | None:
    """A ``geometry_msgs/PoseArray``'s pose count and the (x, y) of its first ``n_first``
    poses as float64, or None (decode instead)."""
    lay = layout(raw)
    if lay is None:
        return None
    data = raw.data
    pos = _header_end(raw, lay)
    if pos is None:
        return None
    pos = _align(pos, 4, lay)
    count = _u32(data, pos, lay)
    if count is None:
        return None
    pos = _align(pos + 4, 8, lay) if count else pos + 4
    end = pos + _POSE_BYTES * count
    if not _fits(end, data, lay):
        return None
    n = min(count, n_first)
    poses = _array(data, pos, n * 7, "f8", lay).reshape(n, 7)
    return count, poses[:, :2].astype(np.float64)


def raw_compressed_image_data(raw: RawMessage) -> memoryview | None:
    """A ``sensor_msgs/CompressedImage``'s data bytes (a view), or None (decode instead)."""
    lay = layout(raw)
    if lay is None:
        return None
    data = raw.data
    pos = _header_end(raw, lay)
    if pos is None:
        return None
    pos = _string_end(data, pos, lay)  # format
    if pos is None:
        return None
    pos = _align(pos, 4, lay)
    size = _u32(data, pos, lay)
    if size is None or not _fits(pos + 4 + size, data, lay):
        return None
    return memoryview(data)[pos + 4 : pos + 4 + size]
