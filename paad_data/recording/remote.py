"""Recordings on object storage: found under a URL prefix, read with ranged requests
where the format has an index (a standalone MCAP with a summary), else staged to a local
scratch folder first, within a size bound.

Ranged reads: the MCAP reader takes a seekable fsspec file (``RemoteFile``), reads the
footer and summary, then only the chunks it needs. Extraction reads every chunk and
hashes every byte for the shard's name, so it stages the recording once instead
(docs/performance.md compares both).
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from paad_data.recording.detect import METADATA_FILE, STORAGE_SUFFIXES, TRUTH_SUFFIX
from paad_data.storage.errors import StorageError
from paad_data.storage.fs import filesystem, translate
from paad_data.storage.location import READ_ONLY_SCHEMES, basename, redact, scheme_of

log = logging.getLogger(__name__)

RECORDING_SUFFIXES = (".bag", ".mcap", ".db3", *STORAGE_SUFFIXES)
# A stage leaves this much of its file system free, and takes at most PAAD_STAGE_MAX_BYTES.
STAGE_MARGIN_BYTES = 1 << 30
STAGE_LIMIT_ENV = "PAAD_STAGE_MAX_BYTES"
# Ranged reads: fsspec's read-ahead block (each request at least this long).
BLOCK_BYTES = 1 << 20


@dataclass(frozen=True)
class Origin:
    """Where a staged recording came from: its URL, size and modification time (the
    shard's ``recording`` attribute, and what the next run compares)."""

    url: str
    size: int
    mtime_ns: int


def _mtime_ns(info: dict[str, Any]) -> int:
    stamp = info.get("LastModified") or info.get("mtime") or info.get("updated") or 0
    if hasattr(stamp, "timestamp"):
        return int(stamp.timestamp() * 1_000_000_000)
    try:
        return int(float(stamp) * 1_000_000_000)
    except (TypeError, ValueError):
        return 0


def origin(url: str) -> Origin:
    """Size and modification time of a remote recording (a folder: summed, latest)."""
    fs, path = filesystem(url)
    with translate(url):
        infos = (list(fs.find(path, detail=True).values()) if fs.isdir(path)
                 else [fs.info(path)])
    size = sum(int(i.get("size") or 0) for i in infos)
    return Origin(url, size, max((_mtime_ns(i) for i in infos), default=0))


def find_remote(url: str) -> list[str]:
    """The recordings under ``url``: the object itself, a ROS2 bag folder, or every
    recording file and ROS2 folder below a prefix."""
    from paad_data.storage.dataset import check_bucket

    fs, path = filesystem(url)
    if scheme_of(url) not in ("memory", *READ_ONLY_SCHEMES):  # http(s) has no buckets
        check_bucket(url, fs, path)
    with translate(url):
        if not fs.isdir(path):
            fs.info(path)  # a missing object raises here
            return [url]
        files = sorted(str(k) for k in fs.find(path))
    if not files:
        raise StorageError(f"{redact(url)}: no recordings under this prefix")
    bags = sorted({k.rsplit("/", 1)[0] for k in files if k.endswith("/" + METADATA_FILE)})
    found = [str(fs.unstrip_protocol(b)) for b in bags]
    for key in files:
        if any(key.startswith(b + "/") for b in bags):
            continue
        if key.endswith(RECORDING_SUFFIXES) and not key.endswith(TRUTH_SUFFIX):
            found.append(str(fs.unstrip_protocol(key)))
    return sorted(found)


def stage_limit_setting() -> int | None:
    """``PAAD_STAGE_MAX_BYTES`` as a number of bytes, None where unset; a UsageError
    naming the variable where it is not a whole number of bytes."""
    from paad_data.errors import UsageError

    given = os.environ.get(STAGE_LIMIT_ENV, "").strip()
    if not given:
        return None
    try:
        value = int(given)
    except ValueError:
        value = -1
    if value < 0:
        raise UsageError(f"{STAGE_LIMIT_ENV}={given!r}: give the most bytes a staged recording "
                         "may take, as a whole number (e.g. 50000000000)")
    return value


def stage_limit(scratch: Path) -> int:
    """The most a stage may download into ``scratch``: what leaves the margin free, and
    at most ``PAAD_STAGE_MAX_BYTES`` where set."""
    free = shutil.disk_usage(scratch).free - STAGE_MARGIN_BYTES
    given = stage_limit_setting()
    return free if given is None else min(free, given)


def size_text(n: float) -> str:
    """A number of bytes in the unit that fits: ``812 bytes``, ``3.4 kB``, ``76.0 MB``,
    ``1.2 GB`` (powers of 1000)."""
    if abs(n) < 1000:
        return f"{int(n)} bytes"
    for unit in ("kB", "MB", "GB", "TB"):
        n /= 1000
        if abs(n) < 1000 or unit == "TB":
            break
    return f"{n:.1f} {unit}"


def stage(url: str, scratch: Path) -> tuple[Path, Origin]:
    """Download the recording at ``url`` into ``scratch`` (its own name kept, so shard
    and index names are those of a local copy); the caller removes ``scratch``."""
    found = origin(url)
    limit = stage_limit(scratch)
    if found.size > limit:
        raise StorageError(
            f"{redact(url)}: {size_text(found.size)} to stage, over the "
            f"{size_text(max(limit, 0))} allowed in {scratch} (free space less 1 GiB, "
            f"or {STAGE_LIMIT_ENV}); point TMPDIR at a "
            "larger disk or raise the limit")
    fs, path = filesystem(url)
    folder = scratch / hashlib.sha1(url.encode()).hexdigest()[:12]  # noqa: S324
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / basename(url)
    with translate(url):
        if fs.isdir(path):
            fs.get(path, str(target), recursive=True)
        else:
            fs.get_file(path, str(target))
    log.info("%s: staged %d bytes in %s", redact(url), found.size, target)
    return target, found


@dataclass(frozen=True)
class _Stat:
    st_size: int
    st_mtime_ns: int


class RemoteFile:
    """A remote file seen as a path by the recording readers (rosbags' ROS1 reader, the
    MCAP store): ``open("rb")`` gives a seekable fsspec file whose reads are ranged
    requests of at least ``block_bytes``; ``bytes_read`` counts what they fetched."""

    def __init__(self, url: str, block_bytes: int = BLOCK_BYTES) -> None:
        self.url = url
        self.name = basename(url)
        self.block_bytes = block_bytes
        self._fs, self._path = filesystem(url)
        self._fetched = [0, 0]  # ranged requests, bytes they returned

    def open(self, mode: str = "rb") -> IO[bytes]:
        with translate(self.url):
            handle = self._fs.open(self._path, mode, block_size=self.block_bytes,
                                   cache_type="readahead")
        cache = getattr(handle, "cache", None)
        if cache is not None and hasattr(cache, "fetcher"):
            fetch = cache.fetcher

            def counted(start: int, end: int) -> bytes:
                data: bytes = fetch(start, end)
                self._fetched[0] += 1
                self._fetched[1] += len(data)
                return data

            cache.fetcher = counted
        return handle  # type: ignore[no-any-return]

    def exists(self) -> bool:
        return True

    def stat(self) -> _Stat:
        found = origin(self.url)
        return _Stat(found.size, found.mtime_ns)

    @property
    def requests(self) -> int:
        """Ranged requests made so far by every handle opened."""
        return self._fetched[0]

    @property
    def bytes_read(self) -> int:
        """Bytes fetched from the store so far by every handle opened."""
        return self._fetched[1]

    def is_file(self) -> bool:
        return True

    def __str__(self) -> str:
        return redact(self.url)


def head(url: str, n: int = 16) -> bytes:
    fs, path = filesystem(url)
    with translate(url):
        return bytes(fs.cat_file(path, start=0, end=n))


def locations(given: Sequence[str | Path]) -> list[str | Path]:
    """Recordings named by ``given``: local ones through ``find_recordings``, URLs by
    ``find_remote``."""
    from paad_data.recording.detect import find_recordings
    from paad_data.storage.location import as_location, is_url

    local: list[Path] = []
    remote: list[str] = []
    for item in given:
        where = as_location(item)
        if is_url(where):
            remote.extend(find_remote(str(where)))
        else:
            local.append(Path(where))
    out: list[str | Path] = list(find_recordings(local)) if local else []
    out.extend(sorted(set(remote)))
    return out


def found_recordings(given: Sequence[str | Path]) -> list[str | Path]:
    """``locations(given)``; a ``UsageError`` naming ``given`` where none is found (an empty
    folder, a folder of other files), so that a command writes nothing for it."""
    from paad_data.errors import UsageError
    from paad_data.storage.location import as_location, text

    found = locations(given)
    if not found:
        raise UsageError("no recordings found in "
                         + ", ".join(text(as_location(g)) for g in given)
                         + " (ROS1 .bag files, ROS2 bag folders, .mcap files)")
    return found


# Ranged reads of a ROS1 bag seek to every chunk's header and index records: small
# blocks, or each seek would fetch a whole chunk's worth of data.
ROS1_BLOCK_BYTES = 64 * 1024


def ranged(url: str, msg_dirs: Sequence[Path] = ()) -> tuple[Any, RemoteFile] | None:
    """The recording at ``url`` opened for ranged reads, with its ``RemoteFile`` (whose
    ``bytes_read`` tells what the reads cost): a standalone MCAP (its summary, then the
    chunks asked for) or a ROS1 bag (its index, then the chunks); None for anything else
    (a folder, a .db3), which is staged instead."""
    from paad_data.errors import PaadError, RecordingError
    from paad_data.recording.detect import MCAP_MAGIC, ROS1_MAGIC
    from paad_data.recording.reader import describe

    fs, path = filesystem(url)
    with translate(url):
        if fs.isdir(path):
            return None
    dirs = tuple(Path(d) for d in msg_dirs)
    try:
        magic = head(url)
        if magic.startswith(MCAP_MAGIC):
            from paad_data.recording.mcap_store import McapStore

            remote = RemoteFile(url)
            with translate(url):
                return McapStore(remote, [remote], dirs), remote  # type: ignore[arg-type, list-item]
        if magic.startswith(ROS1_MAGIC):
            from paad_data.recording.ros1 import Ros1Bag

            remote = RemoteFile(url, ROS1_BLOCK_BYTES)
            with translate(url):
                return Ros1Bag(remote, dirs), remote  # type: ignore[arg-type]
    except PaadError as err:
        if _no_ranges(err):
            return None
        raise
    except Exception as err:
        if _no_ranges(err):
            return None
        raise RecordingError(f"{redact(url)}: cannot be read ({describe(err)})") from err
    return None


def _no_ranges(err: BaseException | None) -> bool:
    """Whether ``err`` (or what caused it) is fsspec's word that the server answers no
    range requests (``python -m http.server``): such a recording is staged instead."""
    while err is not None:
        if "support range requests" in str(err) or "block_size=0" in str(err):
            return True
        err = err.__cause__ or err.__context__
    return False
