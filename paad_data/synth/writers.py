"""One writer per output format, each with the format's own library, as ROS tools write them.

- ``bag``: ROS1 bag (rosbags.rosbag1), connection headers carry the msg definitions.
- ``ros2`` / ``ros2-mcap``: ROS2 bag folder (rosbags.rosbag2, version 9), sqlite3 or MCAP.
- ``mcap``: standalone MCAP, profile ``ros1``, ``ros1msg`` schemas, ROS1 serialisation
  (what converting a ROS1 bag to MCAP gives).
- ``mcap-cdr``: standalone MCAP, profile ``ros2``, ``ros2msg`` schemas, CDR.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, Final, Protocol

from paad_data.synth.messages import CALLERIDS, MSGTYPES, ROLES, TOPICS, Outgoing, to_msg, typestore

FORMATS: Final = ("bag", "ros2", "ros2-mcap", "mcap", "mcap-cdr")
SUFFIXES: Final = {"bag": ".bag", "ros2": "", "ros2-mcap": "", "mcap": ".mcap", "mcap-cdr": ".mcap"}
LIBRARY: Final = "paad-data synth"


class FormatWriter(Protocol):
    """Writes format-free messages into one recording; ``close`` finishes the file."""

    def write(self, out: Outgoing) -> None: ...

    def close(self) -> None: ...


class _Base:
    def __enter__(self) -> _Base:
        return self

    def __exit__(
        self, typ: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


class Ros1BagWriter(_Base):
    """A ROS1 ``.bag`` (uncompressed chunks, as ``rosbag record`` writes by default)."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag1 import Writer

        self._store = typestore(1)
        self._writer = Writer(path)
        self._writer.open()
        self._conns = {
            role: self._writer.add_connection(
                TOPICS[role], MSGTYPES[role], typestore=self._store, callerid=CALLERIDS[role]
            )
            for role in ROLES
        }

    def write(self, out: Outgoing) -> None:
        msg = to_msg(self._store, 1, out)
        data = self._store.serialize_ros1(msg, MSGTYPES[out.role])
        self._writer.write(self._conns[out.role], out.log_ns, data)

    def close(self) -> None:
        self._writer.close()


class Ros2BagWriter(_Base):
    """A ROS2 bag folder, storage ``sqlite3`` or ``mcap``, CDR messages."""

    def __init__(self, path: Path, storage: str) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._store = typestore(2)
        self._writer = Writer(path, version=9, storage_plugin=plugin)
        self._writer.open()
        self._conns = {
            role: self._writer.add_connection(TOPICS[role], MSGTYPES[role], typestore=self._store)
            for role in ROLES
        }

    def write(self, out: Outgoing) -> None:
        msg = to_msg(self._store, 2, out)
        data = self._store.serialize_cdr(msg, MSGTYPES[out.role])
        self._writer.write(self._conns[out.role], out.log_ns, data)

    def close(self) -> None:
        self._writer.close()


class McapFileWriter(_Base):
    """A standalone ``.mcap`` with ROS1 (``ros_version=1``) or ROS2 CDR encoding, lz4 chunks."""

    def __init__(self, path: Path, ros_version: int) -> None:
        from mcap.writer import CompressionType, Writer

        self._ros = ros_version
        self._store = typestore(ros_version)
        self._file: BinaryIO = path.open("wb")
        self._writer = Writer(self._file, chunk_size=4 << 20, compression=CompressionType.LZ4)
        self._writer.start(profile="ros1" if ros_version == 1 else "ros2", library=LIBRARY)
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        for role in ROLES:
            text, md5 = self._store.generate_msgdef(MSGTYPES[role], ros_version=ros_version)
            name = MSGTYPES[role] if ros_version == 2 else MSGTYPES[role].replace("/msg/", "/")
            schema = self._writer.register_schema(
                name=name, encoding="ros1msg" if ros_version == 1 else "ros2msg",
                data=text.encode(),
            )
            meta = {"md5sum": md5, "callerid": CALLERIDS[role]} if ros_version == 1 else {}
            self._channels[role] = self._writer.register_channel(
                topic=TOPICS[role], message_encoding="ros1" if ros_version == 1 else "cdr",
                schema_id=schema, metadata=meta,
            )
            self._seq[role] = 0

    def write(self, out: Outgoing) -> None:
        msg = to_msg(self._store, self._ros, out)
        if self._ros == 1:
            data = self._store.serialize_ros1(msg, MSGTYPES[out.role])
        else:
            data = self._store.serialize_cdr(msg, MSGTYPES[out.role])
        self._writer.add_message(
            self._channels[out.role], log_time=out.log_ns, data=bytes(data),
            publish_time=out.log_ns, sequence=self._seq[out.role],
        )
        self._seq[out.role] += 1

    def close(self) -> None:
        try:
            self._writer.finish()  # type: ignore[no-untyped-call]
        finally:
            self._file.close()


def open_writer(path: Path, fmt: str) -> Any:
    """The writer of ``fmt`` at ``path`` (which must not exist yet)."""
    if fmt == "bag":
        return Ros1BagWriter(path)
    if fmt in ("ros2", "ros2-mcap"):
        return Ros2BagWriter(path, "mcap" if fmt == "ros2-mcap" else "sqlite3")
    if fmt in ("mcap", "mcap-cdr"):
        return McapFileWriter(path, 1 if fmt == "mcap" else 2)
    raise ValueError(f"unknown format {fmt!r}")
