"""Extraction into a dataset on object storage: sweep what a killed run left, plan from
the committed shards' metadata, run the jobs (each commits its own shard), then write
dataset.json and the index last (docs/dataset-format.md, "On object storage")."""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.extraction.executors import Executor, LocalExecutor
from paad_data.extraction.pipeline import ProgressFn
from paad_data.extraction.plan import existing_shards, outcome_of, plan, run_jobs
from paad_data.extraction.shard import ExtractResult
from paad_data.storage.dataset import META_ARRAYS, RemoteDataset
from paad_data.storage.location import Location
from paad_data.store.index import write_index


def extract_to_store(
    recordings: Sequence[Location], url: str, config: ExtractConfig, *,
    msg_dirs: Sequence[Path], workers: int | None, force: bool, progress: ProgressFn | None,
    executor: Executor | None,
) -> list[ExtractResult]:
    """``extract.run.extract`` for a dataset at ``url``: the same results, byte for byte."""
    from paad_data.recording.remote import found_recordings

    store = RemoteDataset(url)
    store.check_reachable()
    paths = found_recordings(recordings)
    store.sweep()  # shards a killed run left uncommitted
    with tempfile.TemporaryDirectory(prefix="paad-index-") as tmp:
        mirror = Path(tmp) / "dataset"
        had_index = store.exists(names.INDEX_FILE)
        store.pull(mirror, arrays=META_ARRAYS)
        results, jobs = plan(paths, existing_shards(mirror), config, force=force)
        pool = executor if executor is not None else LocalExecutor(workers)
        try:
            failures = run_jobs(pool, jobs, results, target=url, config=config,
                                msg_dirs=msg_dirs, progress=progress, single=len(paths) == 1)
        finally:
            store.sweep()  # what failed tasks left
            manifests = store.pull(mirror, arrays=META_ARRAYS)
            if manifests or had_index:
                write_index(mirror)
                store.put_files(mirror, [names.DATASET_META_FILE, names.INDEX_FILE])
    return outcome_of(url, paths, results, failures)
