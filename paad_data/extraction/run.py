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
from paad_data.extraction.executors import Executor, Job, LocalExecutor
from paad_data.extraction.pipeline import ProgressFn
from paad_data.extraction.shard import (
    HELPER_MIN_BYTES,
    ExtractResult,
    extract_recording,
    recording_day,
    shard_name,
    size_mtime,
    usable_cores,
)
from paad_data.health import summary_line
from paad_data.recording import find_recordings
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


def _up_to_date(path: Path, attrs: dict[str, Any], config: ExtractConfig) -> bool:
    if attrs.get(names.ATTR_CONFIG_HASH) != config.sha256():
        return False
    rec = attrs[names.ATTR_RECORDING]
    if [rec.get("size"), rec.get("mtime_ns")] == list(size_mtime(path)):
        return True
    return bool(rec.get("sha256") == recording_sha256(path))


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
    created = NewDataset(dataset)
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
                                         attrs[names.ATTR_DROPS], attrs[names.ATTR_SKIPS], True,
                                         summary_line(attrs.get(names.ATTR_HEALTH))))
            continue
        todo.append((len(results), path, known[0] if known else None))
        results.append(None)
    jobs = [Job(slot, path, old) for slot, path, old in todo]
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
    done = [r for r in results if r is not None]
    if failures:
        lines = "; ".join(f"{f.recording}: {f.error}" for f in failures)
        raise IncompleteRunError(
            f"{dataset}: {len(failures)} of {len(paths)} recording(s) failed, the index holds "
            f"the other {len(done)}: {lines}; fix them and rerun (done ones are kept)",
            completed=done, failed=failures)
    return done


