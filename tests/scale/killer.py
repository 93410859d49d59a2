"""The worker plugin of the local-disk cluster test: killed once while it writes a shard,
as soon as the first chunk file is in the task's temporary shard folder (``KillOnce``)."""

from __future__ import annotations

import re
from pathlib import Path

from dask_kill import KillOnce as _KillOnce

from paad_data import names
from paad_data.extraction.executors import TASK_PREFIX


def temporary_shards(shards: Path, key: str) -> list[Path]:
    """The folders extract_recording writes the key's recording into before the rename
    (named by the recording's file name, then a hash of its resolved path)."""
    recording = key[len(TASK_PREFIX):].split("-", 2)[2]
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", recording)
    return sorted(shards.glob(f"{names.TMP_PREFIX}{safe}-*{names.SHARD_SUFFIX}"))


class KillOnce(_KillOnce):
    def __init__(self, marker: Path, shards: Path) -> None:
        super().__init__(marker)
        self.shards = shards

    def written(self, key: str) -> int:
        return sum(p.is_file() for tmp in temporary_shards(self.shards, key)
                   for p in tmp.rglob("*"))
