"""``paad-data extract``: recordings to shards, then the index, each written atomically.

A shard is written under a temporary name and renamed when complete; the index and
dataset.json are rebuilt from every complete shard last. A recording already extracted
with the same content and config is left alone unless ``force``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.errors import IncompleteRunError
from paad_data.extract.executors import Executor, Failure, Job, LocalExecutor
from paad_data.extract.pipeline import ProgressFn
from paad_data.extract.shard import (
    HELPER_MIN_BYTES,
    ExtractResult,
    extract_recording,
    recording_day,
    recording_key,
    shard_name,
    size_mtime,
    usable_cores,
)
from paad_data.recording.remote import locations
from paad_data.storage.location import Location, is_url, text
from paad_data.store import layout
from paad_data.store.hashing import recording_sha256
from paad_data.store.index import complete_shards, write_index
from paad_data.store.install import NewDataset, recover_installs

__all__ = ["HELPER_MIN_BYTES", "ExtractResult", "extract", "extract_recording",
           "recording_day", "shard_name", "usable_cores"]

log = logging.getLogger(__name__)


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


def _up_to_date(path: Location, attrs: dict[str, Any], config: ExtractConfig) -> bool:
    if attrs.get(names.ATTR_CONFIG_HASH) != config.sha256():
        return False
    rec = attrs[names.ATTR_RECORDING]
    if is_url(path):
        from paad_data.recording.remote import origin

        found = origin(str(path))  # no hash without a download: size and time decide
        return [rec.get("size"), rec.get("mtime_ns")] == [found.size, found.mtime_ns]
    if [rec.get("size"), rec.get("mtime_ns")] == list(size_mtime(Path(path))):
        return True
    return bool(rec.get("sha256") == recording_sha256(Path(path)))


def plan(paths: Sequence[Location], existing: dict[str, tuple[str, dict[str, Any]]],
         config: ExtractConfig, *, force: bool) -> tuple[list[ExtractResult | None], list[Job]]:
    """The results of the recordings left alone (unchanged since their shard), by slot,
    and a job for each of the others (None in its slot)."""
    results: list[ExtractResult | None] = []
    jobs: list[Job] = []
    for path in paths:
        known = existing.get(recording_key(path))
        if known is not None and not force and _up_to_date(path, known[1], config):
            log.info("%s: already extracted into %s; unchanged", text(path), known[0])
            attrs = known[1]
            results.append(ExtractResult(path, known[0], attrs[names.ATTR_N_SAMPLES],
                                         attrs[names.ATTR_DROPS], attrs[names.ATTR_SKIPS], True))
            continue
        jobs.append(Job(len(results), path, known[0] if known else None))
        results.append(None)
    return results, jobs


def outcome_of(dataset: Location, paths: Sequence[Location],
               results: list[ExtractResult | None], failures: Sequence[Failure]
               ) -> list[ExtractResult]:
    """What completed; IncompleteRunError listing the failures, if any."""
    done = [r for r in results if r is not None]
    if failures:
        lines = "; ".join(f"{f.recording}: {f.error}" for f in failures)
        raise IncompleteRunError(
            f"{text(dataset)}: {len(failures)} of {len(paths)} recording(s) failed, the index "
            f"holds the other {len(done)}: {lines}; fix them and rerun (done ones are kept)",
            completed=done, failed=failures)
    return done


def extract(
    recordings: Sequence[Location],
    dataset: Location,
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
    if is_url(dataset):
        from paad_data.extract.remote import extract_to_store

        return extract_to_store(recordings, str(dataset), config, msg_dirs=msg_dirs,
                                workers=workers, force=force, progress=progress,
                                executor=executor)
    dataset = Path(dataset)
    paths = locations(recordings)
    created = NewDataset(dataset)
    layout.shards_dir(dataset).mkdir(parents=True, exist_ok=True)
    if recover_installs(dataset):
        write_index(dataset)
    results, jobs = plan(paths, _existing(dataset), config, force=force)
    pool = executor if executor is not None else LocalExecutor(workers)
    try:
        outcome = pool.run(jobs, dataset, config, tuple(msg_dirs), progress)
        for job in jobs:
            if job.slot in outcome.results:
                results[job.slot] = outcome.results[job.slot]
        failures = outcome.failures
        if len(paths) == 1 and failures and failures[0].exception is not None:
            raise failures[0].exception  # one recording: its own error and exit code
    finally:
        # A first extraction that made nothing leaves no dataset behind; otherwise the
        # index is rebuilt from the complete shards (an earlier dataset's stay as they were).
        if not created.discard_if_empty():
            write_index(dataset)
    return outcome_of(dataset, paths, results, failures)
