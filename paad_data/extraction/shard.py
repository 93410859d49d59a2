"""One recording into one shard: the streaming pass, the shard's attributes, its content
name, and its atomic install (``paad_data.store.install``)."""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import logging
import os
import re
import shutil
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import paad_data
from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.errors import EmptyRecordingError
from paad_data.extraction.pipeline import Outcome, ProgressFn, RecordingPass
from paad_data.health import summary_line
from paad_data.storage.location import Location, is_url
from paad_data.store import layout
from paad_data.store.hashing import RecordingHash
from paad_data.store.install import install_shard

if TYPE_CHECKING:
    from paad_data.recording.remote import Origin

log = logging.getLogger(__name__)
_NS = 1_000_000_000
# The helper process costs about 0.3 s to start (Python, numpy, cv2) and saves about a
# third of the per-sample work: worth it from about a minute of 30 Hz camera recording.
HELPER_MIN_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class ExtractResult:
    """One recording's result; ``up_to_date`` when it was already extracted and left alone."""

    recording: Location  # a Path, or the URL of a recording on object storage
    shard: str
    n_samples: int
    drops: dict[str, int] = field(default_factory=dict)
    skips: dict[str, int] = field(default_factory=dict)
    up_to_date: bool = False
    health: str = ""  # the health summary line (paad_data.health.summary_line)
    # The recording whose shard already holds this one's content (a copy under the same
    # file name): not extracted again, no samples of its own.
    copy_of: str = ""


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every OS
        return os.cpu_count() or 1


def size_mtime(path: Path) -> tuple[int, int]:
    files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
    stats = [f.stat() for f in files]
    return sum(s.st_size for s in stats), max((s.st_mtime_ns for s in stats), default=0)


def recording_key(location: Location) -> str:
    """How a shard's ``recording`` attribute names its recording: the absolute path, or
    the URL without user, password or query."""
    if is_url(location):
        from paad_data.storage.location import redact

        return redact(str(location))
    return str(Path(location).resolve())


def shard_name(path: Path, sha256: str) -> str:
    """The recording's name plus a short content hash: deterministic, unique per content."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.name).strip(".") or "recording"
    return f"{stem}-{sha256[:12]}"


def recording_day(start_ns: int, name: str, config: ExtractConfig) -> str:
    """config.days[name] if set, else the UTC calendar date of the recording's start."""
    if name in config.days:
        return config.days[name]
    return dt.datetime.fromtimestamp(start_ns / _NS, tz=dt.UTC).date().isoformat()


def _tmp_shard(shards: Path, path: Path) -> Path:
    """Where ``path``'s shard is written before it is complete: named by the recording's
    file name and its resolved path, so that recordings of the same name in other folders,
    extracted in parallel, never share it, and a rerun of the same one clears its own."""
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", path.name)
    where = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:10]
    return shards / f"{names.TMP_PREFIX}{safe}-{where}{names.SHARD_SUFFIX}"


def extract_recording(
    path: Path,
    dataset: Path,
    config: ExtractConfig,
    msg_dirs: Sequence[Path] = (),
    *,
    progress: ProgressFn | None = None,
    replaces: str | None = None,
    helper_process: bool | None = None,
    origin: Origin | None = None,
) -> ExtractResult:
    """Extract one recording into ``dataset/shards``; ``replaces`` is its old shard, if any.

    ``helper_process``: run the per-sample work in a second process (see
    ``paad_data.extraction.helper``); None: when this process may use two cores or more and
    the recording is large enough to repay the helper's start (``HELPER_MIN_BYTES``).
    Callers that already run one recording per core pass False. ``origin``: where a
    staged recording came from (its shard's ``recording`` attribute); recordings and
    datasets on object storage go through ``extract.remote.extract_any``."""
    path, dataset = Path(path), Path(dataset)
    if helper_process is None:
        helper_process = (os.name == "posix" and usable_cores() >= 2
                          and size_mtime(path)[0] >= HELPER_MIN_BYTES)
    shards = layout.shards_dir(dataset)
    shards.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_shard(shards, path)
    if tmp.exists():  # left by an interrupted run of this recording
        shutil.rmtree(tmp)
    hasher = RecordingHash(path)
    # Beside the helper process both cores are busy: the hash takes what they leave idle.
    hasher.start_background(low_priority=helper_process)
    runner = RecordingPass(path, config, msg_dirs, progress, helper_process=helper_process)
    try:
        out = runner.run(tmp)
        sha = hasher.hexdigest()
        _require_samples(path, out, config)
        assert runner.writer is not None
        runner.writer.close(_attrs(path, sha, out, config, origin))
    except BaseException:
        hasher.cancel()  # a failed recording is not read on in the background
        if runner.writer is not None:  # e.g. no samples: its writer thread or process ends
            runner.writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    # How logs and the result name the recording: a staged copy by its URL (no query).
    shown: Location = recording_key(origin.url) if origin else path
    skipped = {k: v for k, v in out.skips.items() if not kept_kind(k)}
    kept = {k: v for k, v in out.skips.items() if kept_kind(k)}
    if out.skips:
        parts = [f"skipped damaged messages: {_counts(skipped)}"] if skipped else []
        parts += [f"counted, kept: {_counts(kept)}"] if kept else []
        log.warning("%s: %s (the shard's %s attribute)", shown, "; ".join(parts),
                    names.ATTR_SKIPS)
    name = shard_name(path, sha)
    with _install_lock(shards):  # the check and the rename, one recording at a time
        other = _holder(dataset, name)
        if name != replaces and other is not None and other != recording_key(
                origin.url if origin else path):
            # The same bytes under the same file name (a copy in another folder) while that
            # recording is still there: installing would replace its shard with this one's
            # and count one shard for two. (A recording moved away is not a copy: its shard
            # is replaced, and names the new place.)
            shutil.rmtree(tmp, ignore_errors=True)
            log.warning("%s: the same content as %s, whose shard %s holds it: no shard "
                        "written for this copy (its samples would be in the dataset twice)",
                        shown, other, name)
            return ExtractResult(shown, name, 0, copy_of=other)
        install_shard(dataset, tmp, name, replaces)
    log.info("%s: %d samples into shard %s", shown, out.n_samples, name)
    health = summary_line(out.health)
    if health and out.health and out.health["findings"]:
        log.warning("%s: health: %s", shown, health)
    return ExtractResult(shown, name, out.n_samples,
                         dict(sorted(out.drops.items())),
                         dict(sorted(out.skips.items())), health=health)


def _holder(dataset: Path, name: str) -> str | None:
    """The recording (its path or URL, as shards store it) whose complete shard is named
    ``name``, while it is still there (a URL is taken to be), or None: no such shard, it
    does not say, or its recording was moved or removed."""
    if not (layout.shard_path(dataset, name) / "zarr.json").is_file():
        return None
    try:
        where = str(layout.shard_attrs(dataset, name)[names.ATTR_RECORDING]["path"])
    except Exception:  # an unreadable shard: replaced, as before
        return None
    return where if is_url(where) or Path(where).exists() else None


@contextlib.contextmanager
def _install_lock(shards: Path) -> Iterator[None]:
    """An exclusive ``flock`` on the dataset's shards folder itself (no lock file), held by
    one worker process at a time while it checks for a copy and installs its shard."""
    if os.name != "posix":  # pragma: no cover - the project runs on Linux
        yield
        return
    import fcntl

    fd = os.open(shards, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def kept_kind(kind: str) -> bool:
    """Whether a ``skips`` kind counts messages that were kept (resampled scans, damaged
    frames kept as decoded, a topic's switch to receive times), not skipped."""
    return kind in ("resampled_beams", "damaged_image") or kind.endswith(
        ("_stamp_backwards", "_stamp_jump"))


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))


def _require_samples(path: Path, out: Outcome, config: ExtractConfig) -> None:
    if out.n_samples == 0:
        raise EmptyRecordingError(_empty_message(path, out, config))


def _empty_message(path: Path, out: Outcome, config: ExtractConfig) -> str:
    drops = _counts(out.drops) or "none"
    skips = _counts(out.skips) or "none"
    beams = ""
    if out.wrong_beams:
        seen = ", ".join(f"{n} ranges ({k} scans)" for n, k in sorted(out.wrong_beams.items()))
        beams = (f"; the LaserScans have {seen}, topics.lidar.n_beams is "
                 f"{config.topics.lidar.n_beams}: set n_beams, or on_wrong_beams = "
                 '"resample"')
    if out.n_ticks == 0:
        silent = ", ".join(f"{r} ({out.topics[r].topic})" for r in out.silent_roles)
        return (f"{path}: no samples: no usable message on {silent or 'every stream at once'}; "
                f"skipped messages: {skips}{beams}")
    if set(out.drops) == {"censored_end"}:  # every tick too close to the end
        span_s = config.sampling.horizon / config.sampling.rate_hz
        length_s = (out.info.end_ns - out.info.start_ns) / _NS
        return (f"{path}: no samples from {out.n_ticks} ticks: the recording is "
                f"{length_s:.1f} s long, and each datapoint needs its "
                f"{config.sampling.horizon}-step horizon ({span_s:.1f} s) recorded after "
                f"it (dropped: {drops})")
    return (f"{path}: no samples from {out.n_ticks} ticks; dropped: {drops}; skipped "
            f"messages: {skips}{beams}; check the topics' max_age_s and the drive mode's "
            "field and autonomous_value")


def _attrs(path: Path, sha: str, out: Outcome, config: ExtractConfig,
           origin: Origin | None = None) -> dict[str, Any]:
    size, mtime = (origin.size, origin.mtime_ns) if origin else size_mtime(path)
    where = recording_key(origin.url) if origin else str(path.resolve())
    topics: dict[str, Any] = {r: {"topic": t.topic, "type": t.msgtype}
                              for r, t in out.topics.items()}
    if config.camera.intrinsics == "camera-info":
        c = out.camera
        topics["camera_info"] = {"focal_px": c.focal_px, "cx_px": c.cx_px, "cy_px": c.cy_px}
    return {
        names.ATTR_RECORDING: {"path": where, "name": path.name, "size": size,
                               "sha256": sha, "mtime_ns": mtime},
        names.ATTR_DAY: recording_day(out.info.start_ns, path.name, config),
        names.ATTR_START_NS: out.info.start_ns,
        names.ATTR_TOPICS: topics,
        names.ATTR_CONFIG: config.to_dict(),
        names.ATTR_CONFIG_HASH: config.sha256(),
        names.ATTR_VERSION: paad_data.__version__,
        names.ATTR_PATH_DRAWING: names.PATH_DRAWING,
        names.ATTR_DROPS: dict(sorted(out.drops.items())),
        names.ATTR_SKIPS: dict(sorted(out.skips.items())),
        names.ATTR_N_SAMPLES: out.n_samples,
    } | ({} if out.health is None else {names.ATTR_HEALTH: out.health})
