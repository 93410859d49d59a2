"""The loaders that deliver a ``ChunkStream``'s batches: DataLoader worker processes, or
threads of this process (``ThreadLoader``, the faster on a CPU)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import torch
from torch.utils.data import DataLoader

from paad_data.errors import PaadError, UsageError
from paad_data.model.stream import Batch, ChunkStream


class ThreadLoader:
    """The DataLoader's iterable-style delivery, from threads of this process: each of
    ``workers`` threads reads and prepares its stride of the chunks (``ChunkStream.batches``)
    and the batches come out round-robin, skipping finished threads, as DataLoader workers'
    do. Nothing crosses a process boundary: on a CPU that saves the copy of every batch
    into shared memory, which costs more than reading it (docs/performance.md). The
    heavy parts (file reads, blosc, cv2, numpy copies) release the GIL.

    Each iteration is one epoch. A thread's error is raised here; leaving the loop early
    stops the threads.
    """

    def __init__(self, stream: ChunkStream, *, workers: int, prefetch: int = 4,
                 pin_memory: bool = False) -> None:
        self.stream = stream
        self.workers = max(1, workers)
        self.prefetch = prefetch
        self.pin_memory = pin_memory  # page-locked batches, for copies to a GPU

    def __iter__(self) -> Iterator[Batch]:
        import queue
        import threading

        stream = self.stream
        epoch = stream.epoch
        stream.epoch += 1
        stop = threading.Event()
        queues: list[queue.Queue[Any]] = [queue.Queue(self.prefetch) for _ in range(self.workers)]

        def put(q: queue.Queue[Any], item: Any) -> bool:
            while not stop.is_set():
                try:
                    q.put(item, timeout=0.1)
                except queue.Full:
                    continue
                else:
                    return True
            return False

        def work(k: int) -> None:
            try:
                for made in stream.batches(epoch, k, self.workers):
                    batch = {key: v.pin_memory() for key, v in made.items()} \
                        if self.pin_memory else made
                    if not put(queues[k], batch):
                        return
                put(queues[k], _DONE)
            except BaseException as err:  # raised in the consuming thread
                put(queues[k], _Failed(err))

        threads = [threading.Thread(target=work, args=(k,), daemon=True,
                                    name=f"loader-{k}") for k in range(self.workers)]
        for thread in threads:
            thread.start()
        try:
            live = list(range(self.workers))
            while live:
                for k in list(live):
                    item = queues[k].get()
                    if item is _DONE:
                        live.remove(k)
                    elif isinstance(item, _Failed):
                        raise item.error
                    else:
                        yield item
        finally:
            stop.set()
            for thread in threads:
                thread.join()


_DONE = object()


@dataclass(frozen=True)
class _Failed:
    error: BaseException


def _one_thread(_worker: int) -> None:
    torch.set_num_threads(1)  # workers share the cores with the training process


LOADER_KINDS = ("processes", "threads")


class WorkerLoader(DataLoader[Batch]):
    """A DataLoader whose workers' ``PaadError`` s reach the caller as they were raised,
    one line, not as torch's re-raise (``Caught ChunkError in DataLoader worker process 0.
    Original Traceback ...``: the worker's whole traceback in the message)."""

    def __iter__(self) -> Iterator[Batch]:  # type: ignore[override]
        return _unwrapped(super().__iter__())


def _unwrapped(batches: Iterator[Batch]) -> Iterator[Batch]:
    try:
        yield from batches
    except PaadError as err:
        raise worker_error(err) from None


def worker_error(err: PaadError) -> PaadError:
    """``err`` as its worker raised it: the message torch wraps (the last line of the
    worker's traceback, ``module.Class: message``), in the same class; ``err`` itself
    where it is no such re-raise."""
    text = str(err)
    if "Original Traceback" not in text:
        return err
    cls = type(err)
    prefix = f"\n{cls.__module__}.{cls.__qualname__}: "
    at = text.rfind(prefix)  # the traceback's last line starts the message, to the end
    if at < 0:
        return err
    try:
        again = cls(text[at + len(prefix):].rstrip("\n"))
    except Exception:  # a class that takes other arguments: as torch gave it
        return err
    again.__dict__.update(err.__dict__)
    return again


def make_loader(
    stream: ChunkStream, *, workers: int, pin_memory: bool = False, kind: str = "processes"
) -> DataLoader[Batch] | ThreadLoader:
    """Ready-made batches from ``workers`` DataLoader processes (persistent across epochs;
    0: in this process), or with ``kind="threads"`` from a ``ThreadLoader``."""
    if kind not in LOADER_KINDS:
        raise UsageError(f"loader {kind!r}: use {' or '.join(LOADER_KINDS)}")
    if kind == "threads" and workers > 0:
        return ThreadLoader(stream, workers=workers, pin_memory=pin_memory)
    return WorkerLoader(
        stream,
        batch_size=None,
        num_workers=workers,
        worker_init_fn=_one_thread if workers > 0 else None,
        pin_memory=pin_memory,
        persistent_workers=workers > 0,
        prefetch_factor=4 if workers > 0 else None,
        # Its own generator: otherwise each new iterator draws from torch's global RNG, and
        # persistent workers (which draw once) would shift dropout and sampling noise.
        generator=torch.Generator().manual_seed(stream.seed),
    )
