"""Shards installed into a dataset: renamed into place when complete, replacing an old
one so that a kill leaves either (``install_shard``); replacements that a kill interrupted
are finished or undone by ``recover_installs``; and a dataset that a first write failed to
make is removed (``NewDataset``). Single files and folders: ``store.atomic``.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy.typing as npt

from paad_data import names
from paad_data.store import layout
from paad_data.store.index import complete_shards

log = logging.getLogger(__name__)


def write_shard(dataset: Path, name: str, arrays: Mapping[str, npt.NDArray[Any]],
                attrs: Mapping[str, Any], *, chunk_samples: int = 32,
                compressor: str = "blosc-lz4",
                compressors: Mapping[str, str] | None = None) -> Path:
    """Write whole arrays (first axis: samples) as shard ``name`` of ``dataset`` with the
    extractor's own writer, and install it; ``compressors`` per array override
    ``compressor``. For data made elsewhere (imports, tests, benchmarks); rebuild the
    index afterwards (``store.index.write_index``)."""
    from paad_data.store.writer import VLEN_BYTES, ArraySpec, ShardWriter

    compressors = compressors or {}
    # An object array of bytes (stored camera files) is written as variable-length bytes.
    specs = [ArraySpec(key, (), VLEN_BYTES) if value.dtype == object
             else ArraySpec(key, tuple(value.shape[1:]), str(value.dtype), compressors.get(key))
             for key, value in arrays.items()]
    lengths = {len(value) for value in arrays.values()}
    if len(lengths) != 1:
        raise ValueError(f"shard {name}: arrays of different lengths {sorted(lengths)}")
    shards = layout.shards_dir(dataset)
    shards.mkdir(parents=True, exist_ok=True)
    tmp = shards / f"{names.TMP_PREFIX}{name}{names.SHARD_SUFFIX}"
    shutil.rmtree(tmp, ignore_errors=True)
    writer = ShardWriter(tmp, specs, chunk_samples, compressor)
    try:
        for i in range(lengths.pop()):
            writer.append({key: value[i] for key, value in arrays.items()})
        writer.close(attrs)
    except BaseException:
        writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    install_shard(dataset, tmp, name, None)
    return layout.shard_path(dataset, name)


class NewDataset:
    """What a command about to write into ``dataset`` found there, so that a first write
    that fails leaves nothing behind (``discard_if_empty``), while an existing dataset is
    left as it was."""

    def __init__(self, dataset: Path) -> None:
        self.dataset = dataset
        self.folder_existed = dataset.exists()
        self.was_dataset = (dataset / names.DATASET_META_FILE).exists()
        self._made = [p for p in (layout.shards_dir(dataset), layout.index_path(dataset),
                                  dataset / names.DATASET_META_FILE) if not p.exists()]

    def discard_if_empty(self) -> bool:
        """Remove what this write created when no complete shard came of it; True if so."""
        if self.was_dataset or complete_shards(self.dataset):
            return False
        if not self.folder_existed:
            shutil.rmtree(self.dataset, ignore_errors=True)
            return True
        for path in self._made:
            if path.is_dir():
                shutil.rmtree(path, ignore_errors=True)
            else:
                path.unlink(missing_ok=True)
        return True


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


