"""A Dask worker plugin that kills its worker process once, while a task runs on it.

The first worker to start an extraction task claims ``marker`` (exclusive create); after
``delay_s`` it writes which task was running into ``marker.fired`` and exits at once, as a
crashed or preempted machine would. Every later attempt, on any worker, finds the marker.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

from distributed import WorkerPlugin


class KillOnce(WorkerPlugin):
    name = "paad-kill-once"

    def __init__(self, marker: Path, delay_s: float) -> None:
        self.marker = marker
        self.delay_s = delay_s
        self.executing: set[str] = set()

    def transition(self, key: Any, start: str, finish: str, **kwargs: Any) -> None:
        key = str(key)
        if not key.startswith("paad-extract-"):
            return
        if finish == "executing":
            self.executing.add(key)
            self._claim(key)
        elif start == "executing":
            self.executing.discard(key)

    def _claim(self, key: str) -> None:
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.write(fd, key.encode())
        os.close(fd)
        threading.Timer(self.delay_s, self._die, (key,)).start()

    def _die(self, key: str) -> None:
        running = key in self.executing
        self.marker.with_suffix(".fired").write_text(f"{key} {running}")
        os._exit(1)
