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
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from paad_data.recording.base import RawMessage
from paad_data.recording.types import ENC_CDR, ENC_ROS1

_LE = struct.Struct("<iI")
_BE = struct.Struct(">iI")
_U32 = (struct.Struct(">I"), struct.Struct("<I"))
_F32 = (struct.Struct(">f"), struct.Struct("<f"))
# seq (ROS1) or encapsulation (CDR), stamp sec and nsec, frame_id's length
_HEAD = (struct.Struct(">4xiII"), struct.Struct("<4xiII"))
_HEAD_BYTES = 16
_CDR_BASE = 4  # CDR alignment counts from the byte after the encapsulation header
_POSE_BYTES = 56  # geometry_msgs/Pose: position xyz + orientation xyzw, float64 each
_SCAN_FLOATS = 7  # LaserScan: angle_min .. range_max, before the ranges
_SCAN_COUNT = 4 * _SCAN_FLOATS  # offset of the ranges' count from the first float
_RANGE_MAX = _SCAN_COUNT - 4
_NS = 1_000_000_000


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



def _string_end(data: bytes | memoryview, pos: int, lay: Layout) -> int | None:
    """The offset after a length-prefixed string at ``pos`` (aligned), if it is valid."""
    if lay.cdr:
        pos = _CDR_BASE + ((pos - _CDR_BASE + 3) & -4)
    if pos + 4 > len(data):
        return None
    end = pos + 4 + _U32[lay.little].unpack_from(data, pos)[0]
    return end if _text_ok(data, pos + 4, end, lay) else None


def _text_ok(data: bytes | memoryview, start: int, end: int, lay: Layout) -> bool:
    """Whether ``data[start:end]`` is a string as rosbags reads it: in bounds, UTF-8, and
    for CDR ending in its NUL terminator."""
    if end > len(data):
        return False
    if lay.cdr:
        if end <= start or data[end - 1] != 0:
            return False
        end -= 1
    try:
        str(data[start:end], "utf-8")
    except UnicodeDecodeError:
        return False
    return True


def _head(raw: RawMessage) -> tuple[Layout, int, int] | None:
    """The layout, header stamp (int ns) and offset after the standard header (stamp,
    frame_id; ROS1 also seq) of ``raw``, if its bytes hold a valid one."""
    lay = layout(raw)
    data = raw.data
    if lay is None or not raw.header or len(data) < _HEAD_BYTES:
        return None
    sec, nsec, size = _HEAD[lay.little].unpack_from(data, 0)
    end = _HEAD_BYTES + size
    if not _text_ok(data, _HEAD_BYTES, end, lay):
        return None
    return lay, sec * _NS + nsec, end


def _fits(end: int, data: bytes | memoryview, lay: Layout) -> bool:
    """Whether a message ending at ``end`` uses its bytes as rosbags requires (ROS1:
    exactly; CDR: up to 3 bytes of final padding)."""
    if lay.cdr:
        return len(data) - 3 <= end <= len(data)
    return end == len(data)


def _aligned(pos: int, size: int, lay: Layout) -> int:
    if not lay.cdr:
        return pos
    return _CDR_BASE + ((pos - _CDR_BASE + size - 1) & -size)


class ScanView(NamedTuple):
    """What extraction reads of a LaserScan: its ranges (a view of the bytes)."""

    ranges: npt.NDArray[np.floating]
    range_max: float


class RawScan(NamedTuple):
    """A LaserScan whose layout was checked but whose ranges are not read yet: its bytes,
    the offset of its first float (angle_min), its beam count and byte order."""

    data: bytes | memoryview
    at: int
    n_ranges: int
    little: bool

    def view(self) -> ScanView:
        """The ranges (a view of the bytes) and range_max."""
        dtype = np.dtype("<f4" if self.little else ">f4")
        ranges = np.frombuffer(self.data, dtype=dtype, count=self.n_ranges,
                               offset=self.at + _SCAN_COUNT + 4)
        range_max = float(_F32[self.little].unpack_from(self.data, self.at + _RANGE_MAX)[0])
        return ScanView(ranges, range_max)


def read_scan(raw: RawMessage) -> tuple[int, RawScan] | None:
    """A ``sensor_msgs/LaserScan``'s header stamp and its checked, unread body: lengths
    and counts only, no arrays. None: decode instead."""
    head = _head(raw)
    if head is None:
        return None
    lay, stamp_ns, pos = head
    data = raw.data
    pos = _aligned(pos, 4, lay)
    count_at = pos + _SCAN_COUNT
    if count_at + 4 > len(data):
        return None
    u32 = _U32[lay.little]
    n_ranges = u32.unpack_from(data, count_at)[0]
    at = count_at + 4 + 4 * n_ranges
    if at + 4 > len(data) or not _fits(at + 4 + 4 * u32.unpack_from(data, at)[0], data, lay):
        return None
    return stamp_ns, RawScan(data, pos, n_ranges, lay.little)


def raw_laser_scan(raw: RawMessage) -> ScanView | None:
    """A ``sensor_msgs/LaserScan``'s ranges and range_max, or None (decode instead)."""
    got = read_scan(raw)
    return None if got is None else got[1].view()


def read_pose_array_xy(raw: RawMessage, n_first: int
                       ) -> tuple[int, tuple[int, npt.NDArray[np.float64]]] | None:
    """A ``geometry_msgs/PoseArray``'s header stamp, pose count and the (x, y) of its
    first ``n_first`` poses as float64, or None (decode instead)."""
    head = _head(raw)
    if head is None:
        return None
    lay, stamp_ns, pos = head
    data = raw.data
    pos = _aligned(pos, 4, lay)
    if pos + 4 > len(data):
        return None
    count = _U32[lay.little].unpack_from(data, pos)[0]
    pos = _aligned(pos + 4, 8, lay) if count else pos + 4
    if not _fits(pos + _POSE_BYTES * count, data, lay):
        return None
    n = min(count, n_first)
    dtype = np.dtype("<f8" if lay.little else ">f8")
    poses = np.frombuffer(data, dtype=dtype, count=n * 7, offset=pos).reshape(n, 7)
    return stamp_ns, (count, poses[:, :2].astype(np.float64))


def raw_pose_array_xy(raw: RawMessage, n_first: int) -> tuple[int, npt.NDArray[np.float64]] | None:
    """A ``geometry_msgs/PoseArray``'s pose count and the (x, y) of its first ``n_first``
    poses as float64, or None (decode instead)."""
    got = read_pose_array_xy(raw, n_first)
    return None if got is None else got[1]


def read_compressed_image(raw: RawMessage) -> tuple[int, memoryview] | None:
    """A ``sensor_msgs/CompressedImage``'s header stamp and data bytes (a view), or None
    (decode instead)."""
    head = _head(raw)
    if head is None:
        return None
    lay, stamp_ns, pos = head
    data = raw.data
    end = _string_end(data, pos, lay)  # format
    if end is None:
        return None
    pos = _aligned(end, 4, lay)
    if pos + 4 > len(data):
        return None
    size = _U32[lay.little].unpack_from(data, pos)[0]
    if not _fits(pos + 4 + size, data, lay):
        return None
    return stamp_ns, memoryview(data)[pos + 4 : pos + 4 + size]


def raw_compressed_image_data(raw: RawMessage) -> memoryview | None:
    """A ``sensor_msgs/CompressedImage``'s data bytes (a view), or None (decode instead)."""
    got = read_compressed_image(raw)
    return None if got is None else got[1]
