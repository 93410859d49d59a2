"""What every recording back end provides: its summary, and its messages in order, either
as raw bytes (``raw_messages``, decoded one by one with ``decode``) or decoded.

This is the contract between ``paad_data.recording`` (opening ROS1 bags, ROS2 bag folders
and MCAP files) and everything downstream (extraction, inspect, replay).
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Protocol

# How the warning about messages on channels whose definitions were lost says why (and
# extraction's TopicError finds it, to say so instead of pointing at the config).
DEFINITIONS_LOST = "whose definitions were in a damaged chunk"


def orphan_note(orphans: dict[int, int], kind: str) -> str:
    """For the error that no message could be recovered: the messages on ``kind``
    (channels, connections) that were found but never defined, if any."""
    if not orphans:
        return ""
    return (f" (besides {sum(orphans.values())} on {kind} "
            f"{', '.join(map(str, sorted(orphans)))}, which are never defined: their "
            "definitions were lost with a damaged chunk or are missing)")


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a recording. ``msgtype`` is normalised as ``pkg/msg/Name`` for ROS
    types; other schemas' names (protobuf, JSON schema) are kept as the file states them,
    and a topic without a schema has ``""``.

    ``message_encoding`` and ``schema_encoding`` are as the recording states them (MCAP's
    names: "ros1", "cdr", "protobuf", "json"; "ros1msg", "ros2msg", "ros2idl",
    "protobuf", "jsonschema", "" for none); only ros1 and cdr messages can be decoded.
    """

    name: str
    msgtype: str
    count: int
    message_encoding: str = ""
    schema_encoding: str = ""


@dataclass(frozen=True)
class RecordingInfo:
    """Summary of a recording, known after opening it (from its index or metadata)."""

    path: Path
    # "ros1", "ros2-sqlite3", "ros2-mcap", "mcap-ros1", "mcap-ros2", or "mcap" for an MCAP
    # holding no ROS data (no ros1/cdr channel and no ros1/ros2 profile).
    format: str
    topics: dict[str, TopicInfo]
    start_ns: int  # first message's receive time
    end_ns: int  # last message's receive time
    message_count: int
    # Problems found while opening that did not stop it (e.g. "truncated: lost ~12 %").
    warnings: tuple[str, ...] = field(default=())
    # The MCAP header's profile as the file states it ("ros1", "ros2", "", ...; several
    # files' distinct profiles joined by ","); "" for ROS1 bags and sqlite3 storage.
    profile: str = ""

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9


class Message(NamedTuple):
    """One decoded message. ``msg`` has the message's fields as attributes (rosbags style:
    ``msg.header.stamp.sec``; uint8[] and float32[] fields as numpy arrays)."""

    topic: str
    log_time_ns: int
    msg: Any


class RawMessage(NamedTuple):
    """One undecoded message: its serialised bytes, and what is needed to read them.

    ``encoding`` is "ros1" or "cdr"; ``header`` says the type starts with a
    ``std_msgs/Header`` of the standard layout (so its stamp can be read from the bytes,
    see ``paad_data.recording.raw``). Back ends fill only the first three fields.
    """

    topic: str
    log_time_ns: int
    data: bytes | memoryview
    msgtype: str = ""
    encoding: str = ""
    header: bool = False


class Recording(Protocol):
    """An open recording. Use as a context manager; ``messages`` streams, never holds."""

    @property
    def info(self) -> RecordingInfo: ...

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        """Decoded messages of ``topics``, in receive-time order."""
        ...

    def raw_messages(self, topics: Collection[str]) -> Iterator[RawMessage]:
        """Undecoded messages of ``topics``, in receive-time order (streamed)."""
        ...

    def decode(self, raw: RawMessage) -> Any:
        """The decoded message, or None for damaged bytes (counted in ``info.warnings``).

        Raises RecordingError when no message of the topic has decoded yet: a wrong
        definition, not a damaged message."""
        ...

    def damaged_skips(self, topics: Collection[str]) -> int:
        """After a pass: messages of ``topics`` skipped because their chunk was damaged
        (a CRC that fails, data that do not decompress); each is warned about."""
        ...

    def close(self) -> None: ...

    def __enter__(self) -> Recording: ...

    def __exit__(self, *exc: object) -> None: ...
