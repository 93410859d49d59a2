"""``paad-data extract --executor dask``: the cluster's status line."""

from __future__ import annotations

from typing import Any


class ClusterLine:
    """One progress line for the whole cluster, updated as each recording completes."""

    def __init__(self, progress: Any) -> None:
        self.progress = progress
        self.task: Any = None

    def __call__(self, status: Any) -> None:
        text = (f"cluster: {status.done}/{status.total} recordings, {status.failed} failed, "
                f"{status.workers} workers")
        if self.task is None:
            self.task = self.progress.add_task(text, total=status.total, samples=0, rate="-")
        self.progress.update(self.task, description=text, completed=status.done + status.failed,
                             samples=status.samples)
