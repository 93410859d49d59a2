"""The worker plugin of the local-disk cluster test: killed once while it writes a shard,
as soon as the first chunk file is in the task's temporary shard folder (``KillOnce``)."""

from __future__ import annotations

import re
from pathlib import Path

from dask_kill import KillOnce as _KillOnce

from paad_data import names
from paad_data.extraction.executors import TASK_PREFIX


def temporary_shard(shards: Path, key: str) -> Path:
    """The folder extract_recording writes the key's recording into before the rename."""
    recording = key[len(TASK_PREFIX):].split("-", 2)[2]
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", recording)
    return shards / f"{names.TMP_PREFIX}{safe}{names.SHARD_SUFFIX}"


class KillOnce(_KillOnce):
    def __init__(self, marker: Path, shards: Path) -> None:
        super().__init__(marker)
        self.shards = shards

    def written(self, key: str) -> int:
        tmp = temporary_shard(self.shards, key)
        return sum(p.is_file() for p in tmp.rglob("*")) if tmp.is_dir() else 0
