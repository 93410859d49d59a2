"""The worker plugin of the object-storage cluster test: killed once while it writes a
shard to the store, as soon as the task's shard has chunk files in the worker's own
scratch folder (``TMPDIR``), where it is written before it is committed (``KillOnce``)."""

from __future__ import annotations

from pathlib import Path

from dask_kill import KillOnce

from paad_data import names


class KillWhileWriting(KillOnce):
    name = "paad-kill-while-writing"

    def __init__(self, marker: Path, scratch: Path) -> None:
        super().__init__(marker)
        self.scratch = scratch

    def written(self, key: str) -> int:
        return len(list(self.scratch.glob(f"paad-extract-*/dataset/{names.SHARDS_DIR}/"
                                          f"{names.TMP_PREFIX}*/*/c/*")))
