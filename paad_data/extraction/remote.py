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
from typing import TYPE_CHECKING

from paad_data.config import ExtractConfig
from paad_data.errors import PaadError
from paad_data.extraction.pipeline import ProgressFn
from paad_data.extraction.shard import ExtractResult, extract_recording
from paad_data.storage.dataset import RemoteDataset
from paad_data.storage.location import Location, is_url, redact
from paad_data.store import layout

if TYPE_CHECKING:
    from paad_data.recording.remote import Origin

log = logging.getLogger(__name__)


def extract_any(
    path: Location, dataset: Location, config: ExtractConfig, msg_dirs: Sequence[Path] = (),
    *, progress: ProgressFn | None = None, replaces: str | None = None,
    helper_process: bool | None = None,
) -> ExtractResult:
    """One recording (local or a URL) into one shard of a dataset (local or a URL):
    ``shard.extract_recording`` where both are local."""
    from paad_data.recording.remote import stage

    if not is_url(path) and not is_url(dataset):
        return extract_recording(Path(path), Path(dataset), config, msg_dirs,
                                 progress=progress, replaces=replaces,
                                 helper_process=helper_process)

    with tempfile.TemporaryDirectory(prefix="paad-extract-") as tmp:
        scratch = Path(tmp)
        local: Path = Path(path) if not is_url(path) else scratch
        origin = None
        if is_url(path):
            (scratch / "recording").mkdir()
            local, origin = stage(str(path), scratch / "recording")
        try:
            return _extract_staged(local, path, dataset, scratch=scratch, config=config,
                                   msg_dirs=msg_dirs, origin=origin, progress=progress,
                                   replaces=replaces, helper_process=helper_process)
        except PaadError as err:
            if origin is not None and len(err.args) == 1 and isinstance(err.args[0], str):
                # An error about the staged copy names the URL (the copy goes with scratch).
                err.args = (err.args[0].replace(str(local), redact(str(path))),)
            raise


def _extract_staged(
    local: Path, path: Location, dataset: Location, *, scratch: Path, config: ExtractConfig,
    msg_dirs: Sequence[Path], origin: Origin | None, progress: ProgressFn | None,
    replaces: str | None, helper_process: bool | None,
) -> ExtractResult:
    """``local`` (``path``'s staged copy, or ``path`` itself) into ``dataset``: directly
    where it is local, else into a scratch dataset whose shard is then committed."""
    if not is_url(dataset):
        return extract_recording(local, Path(dataset), config, msg_dirs, progress=progress,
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
    return dataclasses.replace(result, recording=redact(str(path)) if is_url(path) else path)
