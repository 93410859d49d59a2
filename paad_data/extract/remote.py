"""Extraction with recordings or the dataset on object storage.

A remote recording is staged to a scratch folder (extraction reads and hashes every byte
of it anyway); the shard is made in a scratch dataset as on a local disk, then written to
the store and committed by its manifest (``storage.dataset``). The driver sweeps what a
killed run left, plans from the committed shards' metadata, and writes dataset.json and
the index last. Tasks on Dask workers each commit their own shard.
"""

from __future__ import annotations

import dataclasses
import logging
import tempfile
from collections.abc import Sequence
from pathlib import Path

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.extract.executors import Executor, LocalExecutor
from paad_data.extract.pipeline import ProgressFn
from paad_data.extract.shard import ExtractResult, extract_recording
from paad_data.storage.dataset import META_ARRAYS, RemoteDataset
from paad_data.storage.location import Location, is_url, redact
from paad_data.store import layout
from paad_data.store.index import write_index

log = logging.getLogger(__name__)


def extract_remote_recording(
    path: Location, dataset: Location, config: ExtractConfig, msg_dirs: Sequence[Path] = (),
    *, progress: ProgressFn | None = None, replaces: str | None = None,
    helper_process: bool | None = None,
) -> ExtractResult:
    """One recording (local or a URL) into one shard of a dataset (local or a URL)."""
    from paad_data.recording.remote import stage

    with tempfile.TemporaryDirectory(prefix="paad-extract-") as tmp:
        scratch = Path(tmp)
        local: Path = Path(path) if not is_url(path) else scratch
        origin = None
        if is_url(path):
            (scratch / "recording").mkdir()
            local, origin = stage(str(path), scratch / "recording")
        if not is_url(dataset):
            return extract_recording(local, dataset, config, msg_dirs, progress=progress,
                                     replaces=replaces, helper_process=helper_process,
                                     origin=origin)
        store = RemoteDataset(str(dataset))
        here = scratch / "dataset"
        result = extract_recording(local, here, config, msg_dirs, progress=progress,
                                   helper_process=helper_process, origin=origin)
        store.push_shard(layout.shard_path(here, result.shard), result.shard)
        if replaces and replaces != result.shard:
            store.delete_shard(replaces)
        log.info("%s: shard %s committed", redact(str(dataset)), result.shard)
        return dataclasses.replace(result, recording=path)


def extract_to_store(
    recordings: Sequence[Location], url: str, config: ExtractConfig, *,
    msg_dirs: Sequence[Path], workers: int | None, force: bool, progress: ProgressFn | None,
    executor: Executor | None,
) -> list[ExtractResult]:
    """``extract.run.extract`` for a dataset at ``url``: the same results, byte for byte."""
    from paad_data.extract.run import _existing, outcome_of, plan
    from paad_data.recording.remote import locations

    store = RemoteDataset(url)
    store.check_reachable()
    paths = locations(recordings)
    store.sweep()  # shards a killed run left uncommitted
    with tempfile.TemporaryDirectory(prefix="paad-index-") as tmp:
        mirror = Path(tmp) / "dataset"
        had_index = store.exists(names.INDEX_FILE)
        store.pull(mirror, arrays=META_ARRAYS)
        results, jobs = plan(paths, _existing(mirror), config, force=force)
        pool = executor if executor is not None else LocalExecutor(workers)
        try:
            outcome = pool.run(jobs, url, config, tuple(msg_dirs), progress)
            for job in jobs:
                if job.slot in outcome.results:
                    results[job.slot] = outcome.results[job.slot]
            failures = outcome.failures
            if len(paths) == 1 and failures and failures[0].exception is not None:
                raise failures[0].exception
        finally:
            store.sweep()  # what failed tasks left
            manifests = store.pull(mirror, arrays=META_ARRAYS)
            if manifests or had_index:
                write_index(mirror)
                store.put_files(mirror, [names.DATASET_META_FILE, names.INDEX_FILE])
    return outcome_of(url, paths, results, failures)
