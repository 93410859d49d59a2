"""The training loop's batches, for ``paad-data train`` and the Python API alike.

A ``Feed`` is a split's rows read by a ``ChunkStream``, delivered by ``make_loader``'s
threads or processes, then moved to the device and normalised (and colour-jittered, when
asked) as the model takes them. ``paad-data train`` iterates one; so does
``paad_data.Subset.loader``, which therefore gives the same batches in the same order for
the same seed.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from paad_data import names
from paad_data.model.augment import Inputs, Jitter, prepare
from paad_data.model.device import default_workers
from paad_data.model.loader import make_loader
from paad_data.model.ranks import Ranks, rank_seed
from paad_data.model.stream import DEFAULT_CACHE_MB, KEY_INDEX, KEY_WEIGHT, Batch, ChunkStream
from paad_data.store.splits import SplitRows

LOADER_CHOICES = ("auto", "threads", "processes")
_EPOCH_SEED_STEP = 100_003


def epoch_seed(seed: int, epoch: int, ranks: Ranks | None = None) -> int:
    """The seed of dropout, sampling noise and jitter in ``epoch`` (1-based), per rank."""
    return rank_seed(seed * _EPOCH_SEED_STEP + epoch, ranks or Ranks())


@dataclass
class Feed:
    """Epochs of batches over a split, as the training loop sees them."""

    stream: ChunkStream
    loader: Any  # a DataLoader or a ThreadLoader over ``stream``
    device: torch.device
    jitter: Jitter | None  # applied here, on the device (None where the workers jitter)
    seed: int
    ranks: Ranks

    def epoch(self, epoch: int) -> Iterator[tuple[Inputs, Batch]]:
        """One pass over the loader (epoch ``epoch``, 1-based): each batch's model inputs
        on the device, and the batch as the loader gave it (labels, weights, rows)."""
        gen = torch.Generator(device=self.device)
        gen.manual_seed(epoch_seed(self.seed, epoch, self.ranks))
        for batch in self.loader:
            yield prepare(batch, self.device, self.jitter, gen), batch


def make_feed(
    dataset: Path,
    rows: SplitRows,
    fields: tuple[str, ...],
    *,
    batch_size: int,
    seed: int,
    device: torch.device,
    workers: int | None = None,
    jitter: Jitter | None = None,
    kind: str = "auto",
    order: str = "uniform",
    cache_mb: int = DEFAULT_CACHE_MB,
    buffer_samples: int = 512,
    start_epoch: int = 0,
    ranks: Ranks | None = None,
) -> Feed:
    """The feed ``paad-data train`` trains on: shuffled rows of ``rows``.

    On a CPU with loader workers, the workers normalise and jitter beside the training
    process; on a GPU uint8 batches travel (4x fewer bytes) and the GPU normalises them.
    ``kind`` "auto" takes threads on a CPU and processes on a GPU.
    """
    from paad_data.errors import UsageError

    if kind not in LOADER_CHOICES:
        raise UsageError(f"loader {kind!r}: use {', '.join(LOADER_CHOICES)}")
    workers = workers if workers is not None else default_workers(device)
    in_workers = device.type == "cpu" and workers > 0
    if kind == "auto":
        kind = "threads" if device.type == "cpu" else "processes"
    stream = ChunkStream(dataset, rows, fields, batch_size=batch_size, shuffle=True, seed=seed,
                         start_epoch=start_epoch, buffer_samples=buffer_samples, order=order,
                         cache_mb=cache_mb, normalise=in_workers,
                         jitter=jitter if in_workers else None, ranks=ranks)
    loader = make_loader(stream, workers=workers, pin_memory=device.type == "cuda", kind=kind)
    return Feed(stream, loader, device, None if in_workers else jitter, seed, ranks or Ranks())


def model_batch(inputs: Inputs, batch: Batch, device: torch.device) -> dict[str, torch.Tensor]:
    """A feed's batch as one mapping on ``device``: the normalised ``image`` (B,3,240,320),
    ``path_image`` (B,1,128,320) and ``lidar`` (B,1081), with ``label`` (B,10) uint8,
    ``weight`` (B,) and ``index`` (B,), the split file row of each."""
    out = {names.ARR_IMAGE: inputs.image, names.ARR_PATH_IMAGE: inputs.path,
           names.ARR_LIDAR: inputs.lidar}
    for key in (names.ARR_LABEL, KEY_WEIGHT, KEY_INDEX):
        if key in batch:
            out[key] = batch[key].to(device, non_blocking=True)
    return out


class EpochLoader:
    """A feed as an iterable for anyone's training loop: each iteration is the next epoch
    (1, 2, ...), yielding ``model_batch`` dicts."""

    def __init__(self, feed: Feed) -> None:
        self.feed = feed
        self.epoch = feed.stream.epoch  # epochs done

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        self.epoch += 1
        for inputs, batch in self.feed.epoch(self.epoch):
            yield model_batch(inputs, batch, self.feed.device)
