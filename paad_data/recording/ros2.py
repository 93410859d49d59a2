"""ROS2 bags: folders with metadata.yaml (sqlite3 or MCAP storage, split, zstd-compressed),
folders of storage files without metadata, and bare ``.db3`` files.

The storage files are read directly and are the authority on topics and counts; the
metadata only names the files and their compression. (rosbags' reader trusts the
metadata's serialization text and QoS, and can yield nothing from a file that holds
messages when these differ.)
"""

from __future__ import annotations

import contextlib
import heapq
import logging
import shutil
import sqlite3
import tempfile
from collections.abc import Collection, Iterator, Sequence
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML

from paad_data.errors import NotARecordingError, RecordingError
from paad_data.recording.base import RawMessage
from paad_data.recording.detect import METADATA_FILE, SQLITE_MAGIC
from paad_data.recording.mcap_store import MAGIC as MCAP_MAGIC
from paad_data.recording.mcap_store import McapStore
from paad_data.recording.reader import RecordingReader, TopicSpec, describe
from paad_data.recording.types import ENC_CDR, Definition, normalize_msgtype

try:
    from compression import zstd  # type: ignore[import-not-found]
except ImportError:  # Python < 3.14: the backport that rosbags depends on
    from backports import zstd  # type: ignore[import-not-found,no-redef]

log = logging.getLogger(__name__)


def _connect(file: Path) -> sqlite3.Connection:
    """Read-only; ``immutable`` where the folder is read-only and has a stale WAL."""
    try:
        con = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
        con.execute("SELECT count(*) FROM sqlite_master").fetchone()
    except sqlite3.OperationalError:
        con = sqlite3.connect(f"file:{file}?mode=ro&immutable=1", uri=True)
    con.text_factory = lambda raw: raw.decode("utf-8", "replace")
    return con


def unzstd(data: bytes) -> bytes:
    """One message's zstd-compressed data (compression_mode message), decompressed; for
    data that do not decompress, no bytes: the message then does not decode, and is
    skipped and counted as the other damaged messages are (one damaged message does not
    end the recording)."""
    try:
        return bytes(zstd.decompress(data))
    except zstd.ZstdError:
        return b""


class SqliteStore(RecordingReader):
    """One or several rosbag2 sqlite3 files read as one recording."""

    format_name = "ros2-sqlite3"
    encoding = ENC_CDR

    def __init__(self, path: Path, files: Sequence[Path], msg_dirs: Sequence[Path] = (),
                 message_zstd: bool = False) -> None:
        super().__init__(path, msg_dirs)
        self._files = list(files)
        self._message_zstd = message_zstd
        self._ids: list[dict[int, str]] = []
        starts, ends = [], []
        for file in self._files:
            with contextlib.closing(_connect(file)) as con:
                self._ids.append(self._read_topics(con))
                row = con.execute("SELECT min(timestamp), max(timestamp) FROM messages").fetchone()
                if row[0] is not None:
                    starts.append(int(row[0]))
                    ends.append(int(row[1]))
        self._start_ns = min(starts, default=0)
        self._end_ns = max(ends, default=0)

    def _read_topics(self, con: sqlite3.Connection) -> dict[int, str]:
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {"topics", "messages"} <= tables:
            raise NotARecordingError(f"{self.path}: sqlite file is not a rosbag2 database "
                                     f"(no topics/messages tables)")
        defs: dict[str, Definition] = {}
        if "message_definitions" in tables:
            for typ, enc, text in con.execute(
                    "SELECT topic_type, encoding, encoded_message_definition "
                    "FROM message_definitions"):
                if text:
                    defs[normalize_msgtype(typ)] = Definition(
                        text, "idl" if enc == "ros2idl" else "msg")
        counts = dict(con.execute("SELECT topic_id, count(*) FROM messages GROUP BY topic_id"))
        ids: dict[int, str] = {}
        for tid, name, typ, fmt in con.execute(
                "SELECT id, name, type, serialization_format FROM topics"):
            msgtype = normalize_msgtype(typ)
            ids[int(tid)] = name
            old = self._specs.get(name)
            definition = defs.get(msgtype)
            self._specs[name] = TopicSpec(
                msgtype=msgtype, msg_count=(old.msg_count if old else 0) + counts.get(tid, 0),
                definition=definition, encoding=fmt,
                schema_encoding="" if definition is None else
                "ros2idl" if definition.fmt == "idl" else "ros2msg",
            )
        return ids

    def _raw(self, topics: Collection[str]) -> Iterator[RawMessage]:
        cons = [_connect(f) for f in self._files]
        try:
            iters = [self._file_rows(con, ids, topics) for con, ids in zip(cons, self._ids,
                                                                           strict=True)]
            yield from heapq.merge(*iters, key=lambda m: m.log_time_ns)
        finally:
            for con in cons:
                con.close()

    def _file_rows(self, con: sqlite3.Connection, ids: dict[int, str],
                   topics: Collection[str]) -> Iterator[RawMessage]:
        wanted = [tid for tid, name in ids.items() if name in topics]
        if not wanted:
            return
        marks = ",".join("?" * len(wanted))
        rows = con.execute(
            f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({marks}) "  # noqa: S608
            "ORDER BY timestamp, id", wanted)
        for tid, stamp, data in rows:
            yield RawMessage(ids[tid], int(stamp),
                             unzstd(data) if self._message_zstd else data)


class _TempFiles:
    """Decompressed copies of ``.zstd`` storage files, removed on close."""

    def __init__(self) -> None:
        self.folder: Path | None = None

    def plain(self, file: Path) -> Path:
        if not file.name.endswith(".zstd"):
            return file
        if self.folder is None:
            self.folder = Path(tempfile.mkdtemp(prefix="paad-ros2-"))
        out = self.folder / file.name[: -len(".zstd")]
        with zstd.open(file, "rb") as src, out.open("wb") as dst:
            shutil.copyfileobj(src, dst, 1 << 20)
        return out

    def close(self) -> None:
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None


def _load_metadata(folder: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a folder's metadata.yaml, its fields that
    reading uses checked: a RecordingError names the file and the field."""
    yaml_file = folder / METADATA_FILE
    try:
        data = YAML(typ="safe").load(yaml_file.read_text(encoding="utf-8"))
    except Exception as err:  # any YAML problem
        raise RecordingError(
            f"{yaml_file}: not a readable rosbag2 metadata file ({describe(err)})") from err
    key = "rosbag2_bagfile_information"
    if data is None:
        raise RecordingError(f"{yaml_file}: the file is empty; a rosbag2 metadata file "
                             f"holds {key} (remove it to read the storage files directly)")
    info = data.get(key) if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise RecordingError(f"{yaml_file}: no {key} mapping; not a rosbag2 metadata file")
    count = info.get("message_count")
    if count is not None and (isinstance(count, bool) or not isinstance(count, int)
                              or count < 0):
        raise RecordingError(f"{yaml_file}: {key}.message_count is {count!r}, not a "
                             "whole number of messages")
    paths = info.get("relative_file_paths")
    if paths is not None and (not isinstance(paths, list)
                              or not all(isinstance(p, str) for p in paths)):
        raise RecordingError(f"{yaml_file}: {key}.relative_file_paths is {paths!r}, not a "
                             "list of file names")
    mode = info.get("compression_mode")
    if mode is not None and not isinstance(mode, str):
        raise RecordingError(f"{yaml_file}: {key}.compression_mode is {mode!r}, not a name")
    return info


def _kind_of(file: Path) -> str:
    name = file.name.removesuffix(".zstd")
    if name.endswith(".mcap"):
        return "mcap"
    if name.endswith(".db3"):
        return "sqlite3"
    with file.open("rb") as src:
        head = src.read(16)
    return "mcap" if head.startswith(MCAP_MAGIC) else \
        "sqlite3" if head.startswith(SQLITE_MAGIC) else "?"


def open_ros2(path: Path, msg_dirs: Sequence[Path] = ()) -> RecordingReader:
    """A ROS2 bag folder (with or without metadata.yaml) or a bare .db3 file."""
    notes: list[str] = []
    meta: dict[str, Any] = {}
    if path.is_file():
        files = [path]
        notes += [] if (path.parent / METADATA_FILE).is_file() else [
            f"no {METADATA_FILE} beside it: read as a bare storage file, named {path.name} "
            f"(not by its folder {path.parent.name}); other storage files beside it are "
            "separate recordings"]
    elif (path / METADATA_FILE).is_file():
        meta = _load_metadata(path)
        listed = [path / Path(str(p)).name for p in meta.get("relative_file_paths") or []]
        files = [f for f in listed if f.is_file()]
        gone = ", ".join(f.name for f in listed if not f.is_file()) or "none listed"
        if len(files) < len(listed):
            notes.append(f"missing storage files listed in {METADATA_FILE}: {gone}")
        if not files:
            raise RecordingError(f"{path}: none of the storage files that {METADATA_FILE} "
                                 f"lists exists ({gone})")
    else:
        files = sorted(p for p in path.iterdir() if p.is_file()
                       and p.name.endswith((".db3", ".mcap", ".db3.zstd", ".mcap.zstd")))
        notes.append(f"no {METADATA_FILE}: read its {len(files)} storage files directly")
    kinds = {_kind_of(f) for f in files}
    if len(kinds) != 1 or "?" in kinds:
        raise NotARecordingError(f"{path}: storage files of mixed or unknown kinds: "
                                 f"{', '.join(f.name for f in files)}")
    temps = _TempFiles()
    try:
        plain = [temps.plain(f) for f in files]
        per_message = str(meta.get("compression_mode") or "").lower() == "message"
        if kinds == {"mcap"}:
            rec: RecordingReader = McapStore(
                path, plain, msg_dirs, format_name="ros2-mcap",
                decompress=unzstd if per_message else None)
        else:
            rec = SqliteStore(path, plain, msg_dirs, message_zstd=per_message)
    except BaseException:
        temps.close()
        raise
    rec.add_cleanup(temps.close)
    for note in notes:
        rec.warn(note)
    listed_count = int(meta.get("message_count") or 0)
    have = rec.info.message_count
    if listed_count > have:
        rec.warn(f"{METADATA_FILE} lists {listed_count} messages but the storage holds {have}")
    elif meta and have > listed_count:
        log.info("%s: %s lists %d messages, the storage holds %d; using the storage",
                 path, METADATA_FILE, listed_count, have)
    return rec
