"""A Dask worker plugin that kills its worker process once, while it writes a shard to
the store: the first worker to start an extraction task claims ``marker``, watches its own
scratch folder (``TMPDIR``) until that task's shard has chunk files, writes
``marker.fired`` and exits at once, as a pre-empted machine would."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

from distributed import WorkerPlugin

from paad_data import names
from paad_data.extraction.executors import TASK_PREFIX


class KillWhileWriting(WorkerPlugin):
    name = "paad-kill-while-writing"

    def __init__(self, marker: Path, scratch: Path) -> None:
        self.marker = marker
        self.scratch = scratch
        self.executing: set[str] = set()

    def transition(self, key: Any, start: str, finish: str, **kwargs: Any) -> None:
        key = str(key)
        if not key.startswith(TASK_PREFIX):
            return
        if finish == "executing":
            self.executing.add(key)
            if self._claim(key):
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
        while key in self.executing:
            chunks = list(self.scratch.glob(f"paad-extract-*/dataset/{names.SHARDS_DIR}/"
                                            f"{names.TMP_PREFIX}*/*/c/*"))
            if chunks:
                self.marker.with_suffix(".fired").write_text(f"{key}\n{len(chunks)}\n")
                os._exit(1)
            time.sleep(0.002)
        self.marker.with_suffix(".missed").write_text(key)
