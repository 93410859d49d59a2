"""A Dask worker plugin that kills its worker process once, in the middle of writing a shard.

The first worker to start an extraction task claims ``marker`` (exclusive create). It then
watches that task's temporary shard folder; as soon as the first chunk file is there, it
writes ``marker.fired`` (the task key, and what the folder held) and exits at once, as a
crashed or pre-empted machine would. A task that ends before a chunk appears passes the
watch on to the next task this worker starts. Every later attempt finds the marker.
"""

from __future__ import annotations

import os
import re
import threading
import time
from pathlib import Path
from typing import Any

from distributed import WorkerPlugin

from paad_data import names
from paad_data.extraction.executors import TASK_PREFIX


def temporary_shard(shards: Path, key: str) -> Path:
    """The folder extract_recording writes the key's recording into before the rename."""
    recording = key[len(TASK_PREFIX):].split("-", 2)[2]
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", recording)
    return shards / f"{names.TMP_PREFIX}{safe}{names.SHARD_SUFFIX}"


class KillOnce(WorkerPlugin):
    name = "paad-kill-once"

    def __init__(self, marker: Path, shards: Path) -> None:
        self.marker = marker
        self.shards = shards
        self.executing: set[str] = set()
        self.armed = False

    def transition(self, key: Any, start: str, finish: str, **kwargs: Any) -> None:
        key = str(key)
        if not key.startswith(TASK_PREFIX):
            return
        if finish == "executing":
            self.executing.add(key)
            if self.armed or self._claim(key):
                self.armed = False
                threading.Thread(target=self._watch, args=(key,), daemon=True).start()
        elif start == "executing":
            self.executing.discard(key)

    def _claim(self, key: str) -> bool:
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return False
        os.write(fd, key.encode())
        os.close(fd)
        return True

    def _watch(self, key: str) -> None:
        tmp = temporary_shard(self.shards, key)
        while key in self.executing:
            files = [p for p in tmp.rglob("*") if p.is_file()] if tmp.is_dir() else []
            if files:
                self.marker.with_suffix(".fired").write_text(f"{key}\n{len(files)}\n")
                os._exit(1)
            time.sleep(0.002)
        self.armed = True  # finished too soon: watch this worker's next task
