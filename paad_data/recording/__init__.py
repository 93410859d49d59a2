"""Open any robot recording (ROS1 bag, ROS2 bag folder, MCAP, bare .db3) and stream its
messages in receive-time order, decoded or raw."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

from paad_data.errors import PaadError, RecordingError
from paad_data.recording.base import Message, RawMessage, Recording, RecordingInfo, TopicInfo
from paad_data.recording.detect import Kind, detect, find_recordings
from paad_data.recording.raw import raw_header_stamp_ns
from paad_data.recording.reader import RecordingReader, describe

__all__ = [
    "Message",
    "RawMessage",
    "Recording",
    "RecordingInfo",
    "TopicInfo",
    "find_recordings",
    "header_stamp_ns",
    "open_recording",
    "raw_header_stamp_ns",
]


def open_recording(path: Path, msg_dirs: Sequence[Path] = ()) -> RecordingReader:
    """Open ``path`` (format detected from its bytes and layout); use as a context manager.

    Raises a PaadError subclass naming the path for anything that cannot be read.
    """
    path = Path(path)
    kind = detect(path)
    try:
        return _open(kind, path, tuple(Path(d) for d in msg_dirs))
    except PaadError:
        raise
    except Exception as err:  # a library failure on input it cannot parse
        raise RecordingError(f"{path}: cannot be read ({describe(err)})") from err


def _open(kind: Kind, path: Path, msg_dirs: tuple[Path, ...]) -> RecordingReader:
    if kind is Kind.ROS1:
        from paad_data.recording.ros1 import Ros1Bag

        return Ros1Bag(path, msg_dirs)
    if kind is Kind.MCAP:
        from paad_data.recording.mcap_store import McapStore

        return McapStore(path, [path], msg_dirs)
    from paad_data.recording.ros2 import open_ros2

    return open_ros2(path, msg_dirs)


def header_stamp_ns(msg: Any) -> int:
    """``msg.header.stamp`` as int nanoseconds; 0 when the message has no header stamp."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        return 0
    sec = getattr(stamp, "sec", None)
    nsec = getattr(stamp, "nanosec", None)
    if sec is None:  # genpy-style ROS1 time objects
        sec, nsec = getattr(stamp, "secs", 0), getattr(stamp, "nsecs", 0)
    return int(cast(int, sec)) * 1_000_000_000 + int(cast(int, nsec or 0))
