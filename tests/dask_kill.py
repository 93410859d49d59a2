"""The Dask worker plugin the cluster tests share: it kills its worker process once, in
the middle of an extraction task, as a crashed or pre-empted machine would.

The first worker to start an extraction task claims ``marker`` (exclusive create). It then
watches that task until ``written(key)`` (a subclass's: the files the task has written so
far) is above zero, writes ``marker.fired`` (the task key and that count) and exits at
once. A task that ends before anything is written passes the watch on to the next task
this worker starts. Every later attempt finds the marker.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

from distributed import WorkerPlugin

from paad_data.extraction.executors import TASK_PREFIX


class KillOnce(WorkerPlugin):
    name = "paad-kill-once"

    def __init__(self, marker: Path) -> None:
        self.marker = marker
        self.executing: set[str] = set()
        self.armed = False

    def written(self, key: str) -> int:
        """How many files task ``key`` has written so far."""
        raise NotImplementedError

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
        while key in self.executing:
            n = self.written(key)
            if n:
                self.marker.with_suffix(".fired").write_text(f"{key}\n{n}\n")
                os._exit(1)
            time.sleep(0.002)
        self.armed = True  # finished too soon: watch this worker's next task
