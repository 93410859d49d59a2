"""Which kind of recording a path is, and every recording inside folder arguments."""

from __future__ import annotations

import sqlite3
from collections.abc import Sequence
from enum import StrEnum
from pathlib import Path

from paad_data.errors import NotARecordingError, RecordingError, UsageError

ROS1_MAGIC = b"#ROSBAG V"
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
METADATA_FILE = "metadata.yaml"
STORAGE_SUFFIXES = (".db3", ".mcap", ".db3.zstd", ".mcap.zstd")
TRUTH_SUFFIX = ".truth.json"


class Kind(StrEnum):
    """What a path holds, as far as its first bytes or layout tell."""

    ROS1 = "ros1"
    MCAP = "mcap"
    SQLITE = "sqlite3"
    ROS2_DIR = "ros2-dir"  # a folder with metadata.yaml
    STORAGE_DIR = "storage-dir"  # a folder of .db3/.mcap files without metadata.yaml


def _magic(path: Path) -> bytes:
    try:
        with path.open("rb") as src:
            return src.read(16)
    except OSError as err:
        raise RecordingError(f"{path}: cannot be read ({err.strerror})") from err


def _storage_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir()
                  if p.is_file() and p.name.endswith(STORAGE_SUFFIXES))


def detect(path: Path) -> Kind:
    """The kind of recording at ``path``; NotARecordingError when it is none."""
    if not path.exists():
        raise UsageError(f"{path}: no such file or folder")
    if path.is_dir():
        if (path / METADATA_FILE).is_file():
            return Kind.ROS2_DIR
        if _storage_files(path):
            return Kind.STORAGE_DIR
        raise NotARecordingError(
            f"{path}: folder is not a ROS2 bag (no {METADATA_FILE} and no .db3/.mcap files)"
        )
    head = _magic(path)
    if not head:
        raise NotARecordingError(f"{path}: file is empty (0 bytes), not a recording")
    if head.startswith(ROS1_MAGIC):
        return Kind.ROS1
    if head.startswith(MCAP_MAGIC):
        return Kind.MCAP
    if head.startswith(SQLITE_MAGIC):
        return Kind.SQLITE
    raise NotARecordingError(
        f"{path}: not a recording (neither a ROS1 bag, an MCAP file, a .db3 nor a ROS2 bag "
        f"folder; its first bytes are {head[:8]!r})"
    )


def _is_recording_file(path: Path) -> bool:
    if path.name.endswith(TRUTH_SUFFIX) or path.name.endswith(("-shm", "-wal")):
        return False
    try:
        head = _magic(path)
    except RecordingError:
        return False
    if head.startswith((ROS1_MAGIC, MCAP_MAGIC)):
        return True
    if head.startswith(SQLITE_MAGIC):
        return _looks_like_rosbag2_db(path)
    # 0-byte or damaged files named like recordings are still recordings: say so on open.
    return path.suffix in (".bag", ".mcap", ".db3")


def _looks_like_rosbag2_db(path: Path) -> bool:
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as con:
            names = {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
    except sqlite3.Error:
        return path.suffix == ".db3"
    return {"topics", "messages"} <= names


def find_recordings(paths: Sequence[Path]) -> list[Path]:
    """Every recording named by ``paths``, folders expanded; a ROS2 bag folder is one. A
    recording reached twice (named twice, under another spelling, through a symbolic link,
    or inside a folder also given) is listed once, as it was first reached."""
    found: dict[Path, Path] = {}  # resolved path: the path as first reached
    for path in paths:
        if not path.exists():
            raise UsageError(f"{path}: no such file or folder")
        if path.is_file():
            found.setdefault(path.resolve(), path)
            continue
        _walk(path, found)
    return sorted(found.values())


def _walk(folder: Path, found: dict[Path, Path]) -> None:
    if (folder / METADATA_FILE).is_file():
        found.setdefault(folder.resolve(), folder)
        return
    for entry in sorted(folder.iterdir()):
        if entry.is_dir():
            _walk(entry, found)
        elif entry.is_file() and _is_recording_file(entry):
            found.setdefault(entry.resolve(), entry)
