"""``paad-data extract --executor dask``: the executor from the options, and its status line."""

from __future__ import annotations

import logging
from typing import Any

from paad_data.errors import UsageError


def make_executor(
    executor: str, workers: int | None, scheduler: str | None, progress: Any
) -> Any | None:
    """None for ``local`` (extract's process pool), else a DaskExecutor showing its status
    as one more line of the rich ``progress`` (recordings done, samples, failures)."""
    from paad_data.extraction.executors import EXECUTORS, DaskExecutor

    if executor not in EXECUTORS:
        raise UsageError(f"--executor {executor}: use one of {', '.join(EXECUTORS)}")
    if executor == "local":
        if scheduler is not None:
            raise UsageError(f"--scheduler {scheduler}: only with --executor dask")
        return None
    if not logging.getLogger().isEnabledFor(logging.DEBUG):
        # Dask logs every worker's start and stop at INFO; --verbose shows them.
        logging.getLogger("distributed").setLevel(logging.WARNING)
    return DaskExecutor(scheduler, workers=workers, on_status=ClusterLine(progress))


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
