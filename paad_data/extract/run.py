"""``paad-data extract``: recordings to shards, then the index, each written atomically.

A shard is written under a temporary name and renamed when complete; the index and
dataset.json are rebuilt from every complete shard last. A recording already extracted
with the same content and config is left alone unless ``force``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import logging
import os
import re
import shutil
import threading
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import paad_data
from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.errors import EmptyRecordingError, IncompleteRunError
from paad_data.extract.executors import Failure
from paad_data.extract.pipeline import Outcome, Progress, ProgressFn, RecordingPass
from paad_data.recording import find_recordings
from paad_data.store import layout
from paad_data.store.hashing import RecordingHash, recording_sha256
from paad_data.store.index import complete_shards, write_index

if TYPE_CHECKING:
    from paad_data.extract.executors import Executor

log = logging.getLogger(__name__)
_NS = 1_000_000_000
# The helper process costs about 0.3 s to start (Python, numpy, cv2) and saves about a
# third of the per-sample work: worth it from about a minute of 30 Hz camera recording.
HELPER_MIN_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class ExtractResult:
    """One recording's result; ``up_to_date`` when it was already extracted and left alone."""

    recording: Path
    shard: str
    n_samples: int
    drops: dict[str, int] = field(default_factory=dict)
    skips: dict[str, int] = field(default_factory=dict)
    up_to_date: bool = False


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every OS
        return os.cpu_count() or 1


def _size_mtime(path: Path) -> tuple[int, int]:
    files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
    stats = [f.stat() for f in files]
    return sum(s.st_size for s in stats), max((s.st_mtime_ns for s in stats), default=0)


def shard_name(path: Path, sha256: str) -> str:
    """The recording's name plus a short content hash: deterministic, unique per content."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.name).strip(".") or "recording"
    return f"{stem}-{sha256[:12]}"


def recording_day(start_ns: int, name: str, config: ExtractConfig) -> str:
    """config.days[name] if set, else the UTC calendar date of the recording's start."""
    if name in config.days:
        return config.days[name]
    return dt.datetime.fromtimestamp(start_ns / _NS, tz=dt.UTC).date().isoformat()


def _existing(dataset: Path) -> dict[str, tuple[str, dict[str, Any]]]:
    """Complete shards by recording path: ``{path: (shard, attrs)}``."""
    found: dict[str, tuple[str, dict[str, Any]]] = {}
    for shard in complete_shards(dataset):
        try:
            attrs = layout.shard_attrs(dataset, shard)
            found[str(attrs[names.ATTR_RECORDING]["path"])] = (shard, attrs)
        except Exception as err:  # a damaged shard is re-extracted, not trusted
            log.warning("%s: unreadable shard (%s); ignored", shard, err)
    return found


def _up_to_date(path: Path, attrs: dict[str, Any], config: ExtractConfig) -> bool:
    if attrs.get(names.ATTR_CONFIG_HASH) != config.sha256():
        return False
    rec = attrs[names.ATTR_RECORDING]
    if [rec.get("size"), rec.get("mtime_ns")] == list(_size_mtime(path)):
        return True
    return bool(rec.get("sha256") == recording_sha256(path))


def extract_recording(
    path: Path,
    dataset: Path,
    config: ExtractConfig,
    msg_dirs: Sequence[Path] = (),
    *,
    progress: ProgressFn | None = None,
    replaces: str | None = None,
    helper_process: bool | None = None,
) -> ExtractResult:
    """Extract one recording into ``dataset/shards``; ``replaces`` is its old shard, if any.

    ``helper_process``: run the per-sample work in a second process (see
    ``paad_data.extract.helper``); None: when this process may use two cores or more and
    the recording is large enough to repay the helper's start (``HELPER_MIN_BYTES``).
    Callers that already run one recording per core pass False."""
    path = Path(path)
    if helper_process is None:
        helper_process = (os.name == "posix" and usable_cores() >= 2
                          and _size_mtime(path)[0] >= HELPER_MIN_BYTES)
    shards = layout.shards_dir(dataset)
    shards.mkdir(parents=True, exist_ok=True)
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", path.name)
    tmp = shards / f"{names.TMP_PREFIX}{safe}{names.SHARD_SUFFIX}"
    if tmp.exists():
        shutil.rmtree(tmp)
    hasher = RecordingHash(path)
    # Beside the helper process both cores are busy: the hash takes what they leave idle.
    hasher.start_background(low_priority=helper_process)
    runner = RecordingPass(path, config, msg_dirs, progress, helper_process=helper_process)
    try:
        out = runner.run(tmp)
        sha = hasher.hexdigest()
        _require_samples(path, out)
        assert runner.writer is not None
        runner.writer.close(_attrs(path, sha, out, config))
    except BaseException:
        hasher.cancel()  # a failed recording is not read on in the background
        if runner.writer is not None:  # e.g. no samples: its writer thread or process ends
            runner.writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.skips:
        log.warning("%s: skipped damaged messages: %s (the shard's %s attribute)", path,
                    ", ".join(f"{k} {v}" for k, v in sorted(out.skips.items())),
                    names.ATTR_SKIPS)
    name = shard_name(path, sha)
    install_shard(dataset, tmp, name, replaces)
    log.info("%s: %d samples into shard %s", path, out.n_samples, name)
    return ExtractResult(path, name, out.n_samples, dict(sorted(out.drops.items())),
                         dict(sorted(out.skips.items())))


def _require_samples(path: Path, out: Outcome) -> None:
    if out.n_samples == 0:
        raise EmptyRecordingError(_empty_message(path, out))


def _empty_message(path: Path, out: Outcome) -> str:
    drops = ", ".join(f"{k} {v}" for k, v in sorted(out.drops.items())) or "none"
    skips = ", ".join(f"{k} {v}" for k, v in sorted(out.skips.items())) or "none"
    if out.n_ticks == 0:
        silent = ", ".join(f"{r} ({out.topics[r].topic})" for r in out.silent_roles)
        return (f"{path}: no samples: no usable message on {silent or 'every stream at once'}; "
                f"skipped messages: {skips}")
    return (f"{path}: no samples from {out.n_ticks} ticks; dropped: {drops}; skipped "
            f"messages: {skips}; check the topics' max_age_s and the drive mode's field and "
            "autonomous_value")


def _attrs(path: Path, sha: str, out: Outcome, config: ExtractConfig) -> dict[str, Any]:
    size, mtime = _size_mtime(path)
    topics: dict[str, Any] = {r: {"topic": t.topic, "type": t.msgtype}
                              for r, t in out.topics.items()}
    if config.camera.intrinsics == "camera-info":
        c = out.camera
        topics["camera_info"] = {"focal_px": c.focal_px, "cx_px": c.cx_px, "cy_px": c.cy_px}
    return {
        names.ATTR_RECORDING: {"path": str(path.resolve()), "name": path.name, "size": size,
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
    }


def install_shard(dataset: Path, tmp: Path, name: str, replaces: str | None) -> None:
    """Rename the finished shard ``tmp`` into place as ``name``, replacing the shard
    ``replaces`` (and any other already named ``name``).

    Each shard moved aside gets a note naming its replacement before that is renamed in,
    so that after a kill ``recover_installs`` knows whether to restore it or delete it. A
    shard already named ``name`` goes first: it must not pass for the new one in between.
    """
    final = layout.shard_path(dataset, name)
    retired = []
    for shard in dict.fromkeys(s for s in (name, replaces) if s):
        path = layout.shard_path(dataset, shard)
        if path.exists():
            aside = path.with_name(f"{names.ASIDE_PREFIX}{path.name}")
            shutil.rmtree(aside, ignore_errors=True)
            path.replace(aside)
            (aside / names.REPLACED_BY_FILE).write_text(name, encoding="utf-8")
            retired.append(aside)
    tmp.replace(final)
    for aside in retired:
        _delete(aside)


def _delete(folder: Path) -> None:
    """Remove a folder, renamed first so that a kill midway leaves nothing that looks
    restorable (a half-deleted shard)."""
    trash = folder.with_name(f"{names.TRASH_PREFIX}{folder.name}")
    shutil.rmtree(trash, ignore_errors=True)
    folder.replace(trash)
    shutil.rmtree(trash, ignore_errors=True)


def recover_installs(dataset: Path) -> bool:
    """Finish or undo the shard replacements a kill interrupted; True if any was found.

    A shard moved aside whose replacement was never renamed in is restored (the index names
    it); one whose replacement is in place is deleted. Rebuild the index afterwards.
    """
    folder = layout.shards_dir(dataset)
    if not folder.is_dir():
        return False
    found = False
    for entry in sorted(folder.iterdir()):
        if entry.name.startswith(names.TRASH_PREFIX):
            shutil.rmtree(entry, ignore_errors=True)
            continue
        if not entry.name.startswith(names.ASIDE_PREFIX):
            continue
        found = True
        original = entry.with_name(entry.name[len(names.ASIDE_PREFIX):])
        note = entry / names.REPLACED_BY_FILE
        new = note.read_text(encoding="utf-8").strip() if note.is_file() else ""
        if original.exists() or (new and new in complete_shards(dataset)):
            log.info("%s: replaced by shard %s; removing the old copy", original.name, new)
            _delete(entry)
        else:
            note.unlink(missing_ok=True)
            entry.replace(original)
            log.warning("%s: its replacement was interrupted; the old shard is restored",
                        original)
    return found


def _worker(args: tuple[Path, Path, ExtractConfig, tuple[Path, ...], str | None, Any]) -> Any:
    path, dataset, config, msg_dirs, replaces, queue = args
    progress = queue.put if queue is not None else None
    return extract_recording(  # one recording per core already: no helper process
        path, dataset, config, msg_dirs, progress=progress, replaces=replaces,
        helper_process=False,
    )


def extract(
    recordings: Sequence[Path],
    dataset: Path,
    config: ExtractConfig | None = None,
    *,
    msg_dirs: Sequence[Path] = (),
    workers: int | None = None,
    force: bool = False,
    progress: ProgressFn | None = None,
    executor: Executor | None = None,
) -> list[ExtractResult]:
    """Extract every recording (folders are searched) into ``dataset``, then the index.

    Results are the same, byte for byte, whatever the number of worker processes. With
    ``executor`` (e.g. ``executors.DaskExecutor``) the recordings run there, else here. A
    recording that fails does not stop the others: the index is written from those that
    completed, then IncompleteRunError lists the failures; a single recording given raises
    its own error instead.
    """
    config = config or ExtractConfig()
    paths = find_recordings([Path(p) for p in recordings])
    layout.shards_dir(dataset).mkdir(parents=True, exist_ok=True)
    if recover_installs(dataset):
        write_index(dataset)
    existing = _existing(dataset)
    results: list[ExtractResult | None] = []
    todo: list[tuple[int, Path, str | None]] = []
    for path in paths:
        known = existing.get(str(path.resolve()))
        if known is not None and not force and _up_to_date(path, known[1], config):
            log.info("%s: already extracted into %s; unchanged", path, known[0])
            attrs = known[1]
            results.append(ExtractResult(path, known[0], attrs[names.ATTR_N_SAMPLES],
                                         attrs[names.ATTR_DROPS], attrs[names.ATTR_SKIPS], True))
            continue
        todo.append((len(results), path, known[0] if known else None))
        results.append(None)
    n_workers = min(workers or os.cpu_count() or 1, len(todo))
    failures: list[Failure] = []
    try:
        if executor is not None:
            failures = _run_on(executor, todo, results, dataset, config,
                               msg_dirs=tuple(msg_dirs), progress=progress)
        else:
            errors = _run_local(todo, results, dataset, config, msg_dirs=tuple(msg_dirs),
                                n_workers=n_workers, progress=progress)
            if len(paths) == 1 and errors:  # one recording: its own error and exit code
                raise errors[0][1]
            for path, err in errors:
                failures.append(Failure(path, f"{type(err).__name__}: {err}"))
                log.error("%s: failed: %s", path, failures[-1].error)
                log.debug("%s: failure details", path, exc_info=err)
    finally:
        write_index(dataset)
    done = [r for r in results if r is not None]
    if failures:
        lines = "; ".join(f"{f.recording}: {f.error}" for f in failures)
        raise IncompleteRunError(
            f"{dataset}: {len(failures)} of {len(paths)} recording(s) failed, the index holds "
            f"the other {len(done)}: {lines}; fix them and rerun (done ones are kept)",
            completed=done, failed=failures)
    return done


def _run_on(
    executor: Executor, todo: list[tuple[int, Path, str | None]],
    results: list[ExtractResult | None], dataset: Path, config: ExtractConfig, *,
    msg_dirs: tuple[Path, ...], progress: ProgressFn | None,
) -> list[Failure]:
    from paad_data.extract.executors import Job

    jobs = [Job(slot, path, old) for slot, path, old in todo]
    outcome = executor.run(jobs, dataset, config, msg_dirs, progress)
    for job in jobs:
        if job.slot in outcome.results:
            results[job.slot] = dataclasses.replace(outcome.results[job.slot], recording=job.path)
    return outcome.failures


def _run_local(
    todo: list[tuple[int, Path, str | None]],
    results: list[ExtractResult | None],
    dataset: Path,
    config: ExtractConfig,
    *,
    msg_dirs: tuple[Path, ...],
    n_workers: int,
    progress: ProgressFn | None,
) -> list[tuple[Path, Exception]]:
    """Every job here, in order or in a process pool; a failure does not stop the others.

    Fills ``results`` and returns the failed recordings with their errors.
    """
    errors: list[tuple[Path, Exception]] = []
    if n_workers <= 1:
        for slot, path, old in todo:
            try:
                results[slot] = extract_recording(path, dataset, config, msg_dirs,
                                                  progress=progress, replaces=old)
            except Exception as err:  # reported with the others once they are done
                errors.append((path, err))
        return errors
    for slot, path, outcome in _run_parallel(todo, dataset, config, msg_dirs=msg_dirs,
                                             n_workers=n_workers, progress=progress):
        if isinstance(outcome, Exception):
            errors.append((path, outcome))
        else:
            results[slot] = outcome
    return errors


def _run_parallel(
    todo: list[tuple[int, Path, str | None]],
    dataset: Path,
    config: ExtractConfig,
    *,
    msg_dirs: tuple[Path, ...],
    n_workers: int,
    progress: ProgressFn | None,
) -> list[tuple[int, Path, ExtractResult | Exception]]:
    """Each job's result or error, from ``n_workers`` spawned processes."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    manager = ctx.Manager() if progress is not None else None
    queue = manager.Queue() if manager is not None else None
    stop = threading.Event()

    def drain() -> None:
        while queue is not None and progress is not None and not stop.is_set():
            try:
                item: Progress = queue.get(timeout=0.1)
            except Exception:  # noqa: S112 - the queue's Empty; poll again
                continue
            progress(item)

    drainer = threading.Thread(target=drain, daemon=True)
    drainer.start()
    outcomes: list[tuple[int, Path, ExtractResult | Exception]] = []
    try:
        with ProcessPoolExecutor(n_workers, mp_context=ctx) as pool:
            futures = [
                (slot, path, pool.submit(_worker, (path, dataset, config, msg_dirs, old, queue)))
                for slot, path, old in todo
            ]
            for slot, path, future in futures:
                try:
                    outcomes.append((slot, path, future.result()))
                except Exception as err:  # the worker's error, or its death (BrokenProcessPool)
                    outcomes.append((slot, path, err))
    finally:
        stop.set()
        drainer.join()
        if manager is not None:
            manager.shutdown()
    return outcomes
