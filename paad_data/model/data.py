"""Batches for training and evaluation, read from the shards a whole chunk at a time.

Zarr costs about a millisecond per array access, so a sample-at-a-time loader tops out
near 300 samples/s. Here the unit of reading is one chunk of one shard: the chunk order is
shuffled per epoch, chunks are split across DataLoader workers (each opens its shards once),
and an in-memory shuffle buffer mixes samples across chunks. Batches leave the workers as
uint8 images and path images (4x less to move than floats); ``augment.prepare`` normalises
them on the training device.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from paad_data import names
from paad_data.dataset.chunks import ChunkFiles
from paad_data.dataset.layout import open_shard, require_dataset, shard_path
from paad_data.errors import DatasetError, SplitError, UsageError
from paad_data.model.augment import Jitter, normalise_batch
from paad_data.model.distributed import Ranks, unit_slice
from paad_data.render.bev import render_bev_path_image

log = logging.getLogger(__name__)

Batch = dict[str, torch.Tensor]
KEY_INDEX = "index"  # the row of the split file each batch row came from
KEY_WEIGHT = names.COL_WEIGHT
_SPLIT_COLUMNS = (names.COL_SHARD, names.COL_ROW, names.COL_DAY, names.COL_FLIP, names.COL_WEIGHT)


@dataclass(frozen=True)
class SplitRows:
    """A split file with each row's shard, row, flip, weight, day and (T,) label."""

    path: Path
    shards: tuple[str, ...]
    shard_id: npt.NDArray[np.int32]
    row: npt.NDArray[np.int64]
    flip: npt.NDArray[np.bool_]
    weight: npt.NDArray[np.float32]
    day: npt.NDArray[np.str_]
    label: npt.NDArray[np.uint8]

    def __len__(self) -> int:
        return len(self.row)

    def with_labels(self, label: npt.NDArray[np.uint8]) -> SplitRows:
        """The same rows with other labels (the shuffled-label control experiment)."""
        return SplitRows(self.path, self.shards, self.shard_id, self.row, self.flip,
                         self.weight, self.day, label)


def read_split(dataset: Path, split_file: Path) -> SplitRows:
    """Read a split file and the labels of its rows from the shards (one read per shard)."""
    import pyarrow.parquet as pq

    require_dataset(dataset)
    if not split_file.is_file():
        raise SplitError(f"{split_file}: no such split file; run `paad-data split` first")
    try:
        table = pq.read_table(split_file)
    except Exception as err:  # pyarrow raises several unrelated types for damaged files
        raise SplitError(f"{split_file}: unreadable split file: {err}") from err
    missing = [c for c in _SPLIT_COLUMNS if c not in table.column_names]
    if missing:
        raise SplitError(f"{split_file}: missing column(s) {', '.join(missing)}; "
                         "rerun `paad-data split`")
    if table.num_rows == 0:
        raise SplitError(f"{split_file}: the split file has no rows")
    shard_col = np.asarray(table.column(names.COL_SHARD).to_pylist(), dtype=object)
    shards, shard_id = np.unique(shard_col, return_inverse=True)
    row = table.column(names.COL_ROW).to_numpy().astype(np.int64)
    label = np.zeros((len(row), names.HORIZON), dtype=np.uint8)
    for i, shard in enumerate(shards.tolist()):
        labels = open_shard(dataset, shard)[names.ARR_LABEL]
        mine = shard_id == i
        if row[mine].min() < 0 or row[mine].max() >= labels.shape[0]:
            raise DatasetError(f"{split_file}: rows of shard {shard} run past its "
                               f"{labels.shape[0]} samples; the split is from another dataset")
        label[mine] = np.asarray(labels[:])[row[mine]]
    return SplitRows(
        path=split_file,
        shards=tuple(str(s) for s in shards.tolist()),
        shard_id=shard_id.astype(np.int32),
        row=row,
        flip=table.column(names.COL_FLIP).to_numpy(zero_copy_only=False).astype(bool),
        weight=table.column(names.COL_WEIGHT).to_numpy().astype(np.float32),
        day=np.asarray(table.column(names.COL_DAY).to_pylist(), dtype=str),
        label=label,
    )


@dataclass(frozen=True)
class ChunkUnit:
    """One chunk of one shard, and the split rows (positions) that read from it."""

    shard_id: int
    start: int
    stop: int
    positions: npt.NDArray[np.int64]


def plan_chunks(rows: SplitRows, chunk_len: dict[int, int]) -> list[ChunkUnit]:
    """Group the split rows by (shard, chunk); ``chunk_len`` is each shard's chunk length."""
    lengths = np.array([chunk_len[int(s)] for s in range(len(rows.shards))], dtype=np.int64)
    chunk = rows.row // lengths[rows.shard_id]
    order = np.lexsort((rows.row, chunk, rows.shard_id))
    keys = np.stack([rows.shard_id[order], chunk[order]], axis=1)
    cuts = np.flatnonzero((np.diff(keys, axis=0) != 0).any(axis=1)) + 1
    units = []
    for group in np.split(order, cuts):
        sid = int(rows.shard_id[group[0]])
        start = int(chunk[group[0]] * lengths[sid])
        units.append(ChunkUnit(sid, start, start + int(lengths[sid]), group.astype(np.int64)))
    return units


def fields_for(modalities: tuple[str, ...], path_view: str) -> tuple[str, ...]:
    """The shard arrays a model with these inputs needs."""
    fields = [names.ARR_PATH_XY if path_view == "bev" else names.ARR_PATH_IMAGE]
    if "camera" in modalities:
        fields.append(names.ARR_IMAGE)
    if "lidar" in modalities:
        fields.append(names.ARR_LIDAR)
    return tuple(fields)


class ChunkStream(IterableDataset[Batch]):
    """Batches over a split, read by chunk; with ``shuffle``, a new order every epoch.

    Each iteration is one epoch. The epoch counter lives in the object, so persistent
    DataLoader workers (which hold copies) advance in step with the main process. With
    ``normalise`` the batches leave already normalised (and jittered, with ``jitter``):
    for CPU training, this moves that work into the workers.
    """

    def __init__(
        self,
        dataset: Path,
        rows: SplitRows,
        fields: tuple[str, ...],
        *,
        batch_size: int,
        shuffle: bool,
        seed: int = 0,
        start_epoch: int = 0,
        buffer_samples: int = 512,
        normalise: bool = False,
        jitter: Jitter | None = None,
        ranks: Ranks | None = None,
    ) -> None:
        super().__init__()
        self.ranks = ranks or Ranks()  # under torchrun, this rank reads only its units
        self.dataset = dataset
        self.rows = rows
        self.fields = fields
        self.batch_size = batch_size
        self.shuffle = shuffle
        self.seed = seed
        self.epoch = start_epoch
        self.buffer_samples = max(buffer_samples, batch_size)
        self.normalise = normalise
        self.jitter = jitter
        self._arrays: dict[tuple[int, str], ChunkFiles | Any] = {}
        lengths = {}
        for sid, shard in enumerate(rows.shards):
            group = open_shard(dataset, shard)
            missing = [f for f in fields if f not in group]
            if missing:
                raise DatasetError(f"{dataset}: shard {shard} lacks array(s) {missing}; "
                                   "rerun `paad-data extract`")
            lengths[sid] = int(group[fields[0]].chunks[0])
        self.units = plan_chunks(rows, lengths)

    def _array(self, sid: int, field: str) -> ChunkFiles | Any:
        """The field's chunk files where the layout is the writer's, else the zarr array."""
        key = (sid, field)
        if key not in self._arrays:
            folder = shard_path(self.dataset, self.rows.shards[sid]) / field
            files = ChunkFiles.open(folder)
            if files is None:
                log.debug("%s: not the shard writer's layout; reading through zarr", folder)
            self._arrays[key] = files or open_shard(self.dataset, self.rows.shards[sid])[field]
        return self._arrays[key]

    def _read_chunk(self, unit: ChunkUnit) -> _Chunk:
        """The unit's whole chunk of each field: one file read (or array access) each."""
        arrays = {}
        for f in self.fields:
            source = self._array(unit.shard_id, f)
            if isinstance(source, ChunkFiles):
                arrays[f] = source.read(unit.start // source.chunk_len)
            else:
                arrays[f] = np.asarray(source[unit.start : unit.stop])
        return _Chunk(arrays, self.rows.row[unit.positions] - unit.start, unit.positions)

    def read_unit(self, unit: ChunkUnit) -> dict[str, np.ndarray]:
        """The unit's samples (flip rows mirrored), one array access per field."""
        chunk = self._read_chunk(unit)
        n = len(unit.positions)
        batch = self._gather({0: chunk}, np.zeros(n, np.int64), np.arange(n))
        return {k: v.numpy() for k, v in batch.items()}

    def _gather(self, chunks: dict[int, _Chunk], cid: npt.NDArray[np.int64],
                item: npt.NDArray[np.int64]) -> Batch:
        """A batch of the given (chunk, item) samples: each sample is copied once, from
        its decoded chunk into the batch, mirrored on the way where its row says flip."""
        n = len(cid)
        picked = [chunks[int(c)] for c in cid]
        positions = np.array([ch.positions[k] for ch, k in zip(picked, item, strict=True)],
                             dtype=np.int64)
        rows = [int(ch.local[k]) for ch, k in zip(picked, item, strict=True)]
        flips = self.rows.flip[positions].tolist()
        out: dict[str, np.ndarray] = {}
        for field in self.fields:
            first = picked[0].arrays[field]
            buf = np.empty((n, *first.shape[1:]), dtype=first.dtype)
            for j in range(n):
                src = picked[j].arrays[field][rows[j]]
                buf[j] = mirror_sample(field, src) if flips[j] else src
            out[field] = buf
        if names.ARR_PATH_XY in out:
            out[names.ARR_PATH_IMAGE] = np.stack(
                [render_bev_path_image(p) for p in out.pop(names.ARR_PATH_XY)]
            )
        out[names.ARR_LABEL] = self.rows.label[positions]
        out[KEY_WEIGHT] = self.rows.weight[positions]
        out[KEY_INDEX] = positions
        return {k: torch.from_numpy(v) for k, v in out.items()}

    def __iter__(self) -> Iterator[Batch]:
        epoch = self.epoch
        self.epoch += 1
        info = get_worker_info()
        worker, n_workers = (info.id, info.num_workers) if info is not None else (0, 1)
        return self.batches(epoch, worker, n_workers)

    def batches(self, epoch: int, worker: int, n_workers: int) -> Iterator[Batch]:
        """One loader worker's batches of ``epoch``: its stride of the epoch's chunk order."""
        part = unit_slice(self.ranks, worker, n_workers)
        rng = np.random.default_rng([self.seed, epoch, part.start])
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        units = self.units
        if self.shuffle:
            order = np.random.default_rng([self.seed, epoch]).permutation(len(units))
            units = [units[i] for i in order]
        # The shuffle buffer holds decoded chunks and a list of (chunk, item) still to send.
        chunks: dict[int, _Chunk] = {}
        pending = np.zeros((0, 2), dtype=np.int64)
        for cid, unit in enumerate(units[part]):
            chunks[cid] = self._read_chunk(unit)
            n = len(unit.positions)
            pending = np.concatenate([pending, np.stack([np.full(n, cid), np.arange(n)], 1)])
            if len(pending) >= self.buffer_samples:
                if self.shuffle:
                    pending = pending[rng.permutation(len(pending))]
                keep = len(pending) - (self.buffer_samples // 2 if self.shuffle else 0)
                keep -= keep % self.batch_size
                yield from self._send(chunks, pending[:keep], gen)
                pending = pending[keep:]
                live = set(pending[:, 0].tolist())
                chunks = {c: v for c, v in chunks.items() if c in live}
        if len(pending):
            if self.shuffle:
                pending = pending[rng.permutation(len(pending))]
            yield from self._send(chunks, pending, gen)

    def _send(self, chunks: dict[int, _Chunk], pending: npt.NDArray[np.int64],
              gen: torch.Generator) -> Iterator[Batch]:
        for lo in range(0, len(pending), self.batch_size):
            part = pending[lo : lo + self.batch_size]
            batch = self._gather(chunks, part[:, 0], part[:, 1])
            yield normalise_batch(batch, self.jitter, gen) if self.normalise else batch


@dataclass(frozen=True)
class _Chunk:
    """A decoded chunk per field, with the chunk row and split position of each sample."""

    arrays: dict[str, np.ndarray]
    local: npt.NDArray[np.int64]
    positions: npt.NDArray[np.int64]


def mirror_sample(field: str, sample: np.ndarray) -> np.ndarray:
    """One sample of a shard array, mirrored (a view where it can be)."""
    if field in (names.ARR_IMAGE, names.ARR_PATH_IMAGE):
        return sample[:, ::-1]
    if field == names.ARR_LIDAR:
        return sample[::-1]
    if field == names.ARR_PATH_XY:
        mirrored: np.ndarray = sample * np.array([1.0, -1.0], dtype=sample.dtype)
        return mirrored
    return sample


def mirror_rows(field: str, data: np.ndarray, flip: npt.NDArray[np.bool_]) -> np.ndarray:
    """Mirror the rows of one shard array where ``flip``: image and path image left-right,
    path y negated, LiDAR reversed (the scan runs right to left).

    Flipping the path image is within one column of re-projecting the negated path (the
    projection mirrors about column 160, np.flip about 159.5).
    """
    if not flip.any():
        return data
    out = data.copy()
    if field in (names.ARR_IMAGE, names.ARR_PATH_IMAGE):
        out[flip] = data[flip][:, :, ::-1]
    elif field == names.ARR_LIDAR:
        out[flip] = data[flip][:, ::-1]
    elif field == names.ARR_PATH_XY:
        out[flip, :, 1] = -data[flip, :, 1]
    return out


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


def make_loader(
    stream: ChunkStream, *, workers: int, pin_memory: bool = False, kind: str = "processes"
) -> DataLoader[Batch] | ThreadLoader:
    """Ready-made batches from ``workers`` DataLoader processes (persistent across epochs;
    0: in this process), or with ``kind="threads"`` from a ``ThreadLoader``."""
    if kind not in LOADER_KINDS:
        raise UsageError(f"loader {kind!r}: use {' or '.join(LOADER_KINDS)}")
    if kind == "threads" and workers > 0:
        return ThreadLoader(stream, workers=workers, pin_memory=pin_memory)
    return DataLoader(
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
