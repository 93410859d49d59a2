"""``paad-data extract``: recordings to shards, then the index, each written atomically.

A shard is written under a temporary name and renamed when complete; the index and
dataset.json are rebuilt from every complete shard last. A recording already extracted
with the same content and config is left alone unless ``force``.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from pathlib import Path

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.errors import PaadError
from paad_data.extraction.executors import Executor, LocalExecutor
from paad_data.extraction.pipeline import ProgressFn
from paad_data.extraction.plan import existing_shards, outcome_of, plan, run_jobs
from paad_data.extraction.shard import (
    HELPER_MIN_BYTES,
    ExtractResult,
    extract_recording,
    recording_day,
    recording_key,
    shard_name,
    usable_cores,
)
from paad_data.recording.remote import found_recordings
from paad_data.storage.location import Location, is_url, text
from paad_data.store import layout
from paad_data.store.index import complete_shards, write_index
from paad_data.store.install import NewDataset, recover_installs

__all__ = ["HELPER_MIN_BYTES", "ExtractResult", "extract", "extract_recording",
           "recording_day", "shard_name", "usable_cores"]

log = logging.getLogger(__name__)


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
        from paad_data.extraction.to_store import extract_to_store

        return extract_to_store(recordings, str(dataset), config, msg_dirs=msg_dirs,
                                workers=workers, force=force, progress=progress,
                                executor=executor)
    dataset = Path(dataset)
    paths = found_recordings(recordings)  # none found: an error before anything is written
    created = NewDataset(dataset)
    layout.shards_dir(dataset).mkdir(parents=True, exist_ok=True)
    if recover_installs(dataset):
        write_index(dataset)
    results, jobs = plan(paths, existing_shards(dataset), config, force=force)
    pool = executor if executor is not None else LocalExecutor(workers)
    stopped = True  # by an error or an interrupt, until the jobs are done
    interrupted = False
    try:
        failures = run_jobs(pool, jobs, results, target=dataset, config=config,
                            msg_dirs=msg_dirs, progress=progress, single=len(paths) == 1)
        stopped = bool(failures)  # the run's IncompleteRunError comes first
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        # A first extraction that made nothing leaves no dataset behind; otherwise the
        # index is rebuilt from the complete shards (an earlier dataset's stay as they were),
        # and an interrupted run names in dataset.json the recordings it did not do.
        if not created.discard_if_empty():
            _rebuild_index(dataset, _left_out(dataset, paths, interrupted), stopped=stopped)
    return outcome_of(dataset, paths, results, failures)


def _left_out(dataset: Path, paths: Sequence[Location], interrupted: bool) -> list[str]:
    """The recordings an interrupted run did not extract (no complete shard), with those
    an earlier interrupted run left that this one was not given and that still have none.
    A run that is not interrupted reports its failures itself: they are not listed."""
    done = existing_shards(dataset)
    given = {text(p) for p in paths}
    left = [x for x in layout.left_out(dataset) if x not in given
            and recording_key(x) not in done]
    if interrupted:
        left += [text(p) for p in paths if recording_key(p) not in done]
    return left


def _rebuild_index(dataset: Path, left_out: list[str], *, stopped: bool) -> None:
    """The index from the complete shards. A shard it cannot read (a damaged chunk) is
    the run's error, naming it; where the run already stopped on an error of its own,
    that one is reported and this is logged, so that the first cause is not hidden."""
    try:
        write_index(dataset, left_out)
    except PaadError as err:
        if not stopped:
            again = type(err)(f"{err} (met while rebuilding {dataset}/{names.INDEX_FILE})")
            again.__dict__.update(err.__dict__)  # a ChunkError's chunk, rows, ...
            raise again from None
        log.warning("%s: the index was not rebuilt: %s", dataset, err)
        return
    warn_same_content(dataset)


def warn_same_content(dataset: Path) -> None:
    """Warn about shards of recordings with the same content (a copy, or a link under
    another name): their samples would count twice in a split."""
    by_content: dict[str, list[str]] = {}
    for shard in complete_shards(dataset):
        by_content.setdefault(shard.rsplit("-", 1)[-1], []).append(shard)
    for content, shards in sorted(by_content.items()):
        if len(shards) > 1 and re.fullmatch("[0-9a-f]{12}", content):
            log.warning("%s: shards %s hold recordings of the same content (sha256 %s...): "
                        "a copy or a link under another name? Their samples are in the "
                        "dataset %d times; remove all but one (and its shard)", dataset,
                        ", ".join(shards), content, len(shards))
