"""Batches for training and evaluation, read from the shards a whole chunk at a time.

Zarr costs about a millisecond per array access, so a sample-at-a-time loader tops out
near 300 samples/s. Here the unit of reading is one chunk of one shard. Training rows are
shuffled uniformly by default: every epoch draws all rows in a random order, and each
batch is gathered from whole chunks kept in a bounded cache (``ChunkCache``: each chunk is
read once while the data fit). For datasets far larger than the cache, ``order="chunks"``
shuffles the chunk order instead, splits the chunks across loader workers and mixes rows
in a buffer of ``buffer_samples``. Batches leave the workers as
uint8 images and path images (4x less to move than floats); ``augment.prepare`` normalises
them on the training device. Camera frames stored as JPEG/PNG files (source datasets) are
decoded here, in the workers, as each batch is gathered.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch.utils.data import IterableDataset, get_worker_info

from paad_data import names
from paad_data.config import CameraConfig
from paad_data.errors import DatasetError
from paad_data.model.augment import Jitter, frame_normaliser, normalise_batch
from paad_data.model.chunks import ChunkUnit, plan_chunks
from paad_data.model.mirror import mirror_path_image, mirror_sample
from paad_data.model.ranks import Ranks, unit_slice
from paad_data.render.bev import render_bev_path_image
from paad_data.store.chunks import ChunkFiles
from paad_data.store.frames import damaged_frame, decode_frame
from paad_data.store.layout import open_shard, shard_camera, shard_path
from paad_data.store.splits import SplitRows

log = logging.getLogger(__name__)

Batch = dict[str, torch.Tensor]
# How training rows are shuffled: "uniform" draws every row of the epoch in a uniformly
# random order (chunks come from a bounded cache); "chunks" shuffles the chunk order and
# mixes rows in a buffer of ``buffer_samples``, for datasets far larger than the cache.
ORDERS = ("uniform", "chunks")
DEFAULT_CACHE_MB = 4096
_UNIFORM = 0x5EED  # seeds the uniform order apart from the chunk order
KEY_INDEX = "index"  # the row of the split file each batch row came from
KEY_WEIGHT = names.COL_WEIGHT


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
        order: str = "uniform",
        cache_mb: int = DEFAULT_CACHE_MB,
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
        if order not in ORDERS:
            raise ValueError(f"shuffle order {order!r}: use one of {', '.join(ORDERS)}")
        self.order = order
        self._cache_bytes = cache_mb * 2**20
        self.cache = ChunkCache(self._cache_bytes)
        self._arrays: dict[tuple[int, str], ChunkFiles | Any] = {}
        # A mirrored row's path image is drawn anew from its mirrored plan, with the
        # camera its shard was extracted with.
        self._redraw = names.ARR_PATH_IMAGE in fields and bool(rows.flip.any())
        self._read_fields = fields
        if self._redraw and names.ARR_PATH_XY not in fields:
            self._read_fields = (*fields, names.ARR_PATH_XY)
        self._cameras: dict[int, CameraConfig] = {}
        lengths = {}
        for sid, shard in enumerate(rows.shards):
            group = open_shard(dataset, shard)
            self._cameras[sid] = shard_camera(group)
            missing = [f for f in self._read_fields if f not in group]
            if missing:
                raise DatasetError(f"{dataset}: shard {shard} lacks array(s) {missing}; "
                                   "rerun `paad-data extract`")
            lengths[sid] = int(group[fields[0]].chunks[0])
        self.units = plan_chunks(rows, lengths)
        # Each split row's unit and its place in it, for drawing rows in any order.
        self._unit_of = np.zeros(len(rows), dtype=np.int64)
        self._item_of = np.zeros(len(rows), dtype=np.int64)
        for u, unit in enumerate(self.units):
            self._unit_of[unit.positions] = u
            self._item_of[unit.positions] = np.arange(len(unit.positions))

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
        for f in self._read_fields:
            source = self._array(unit.shard_id, f)
            if isinstance(source, ChunkFiles):
                arrays[f] = source.read(unit.start // source.chunk_len)
            else:
                arrays[f] = np.asarray(source[unit.start : unit.stop])
        return _Chunk(arrays, self.rows.row[unit.positions] - unit.start, unit.positions,
                      unit.shard_id)

    def _gather(self, chunks: dict[int, _Chunk], cid: npt.NDArray[np.int64],
                item: npt.NDArray[np.int64], image_done: bool = False) -> Batch:
        """A batch of the given (chunk, item) samples: each sample is copied once, from
        its decoded chunk into the batch, mirrored on the way where its row says flip.
        ``image_done``: the frames are normalised as they are gathered (``_images``)."""
        n = len(cid)
        picked = [chunks[int(c)] for c in cid]
        positions = np.array([ch.positions[k] for ch, k in zip(picked, item, strict=True)],
                             dtype=np.int64)
        rows = [int(ch.local[k]) for ch, k in zip(picked, item, strict=True)]
        flips = self.rows.flip[positions].tolist()
        out: dict[str, np.ndarray] = {}
        for field in self.fields:
            if field == names.ARR_IMAGE:
                out[field] = (self._normalised_images(picked, rows, flips) if image_done
                              else self._images(picked, rows, flips))
                continue
            first = picked[0].arrays[field]
            buf = np.empty((n, *first.shape[1:]), dtype=first.dtype)
            redraw = self._redraw and field == names.ARR_PATH_IMAGE
            for j in range(n):
                if not flips[j]:
                    buf[j] = picked[j].arrays[field][rows[j]]
                elif redraw:
                    plan = picked[j].arrays[names.ARR_PATH_XY][rows[j]]
                    buf[j] = mirror_path_image(plan, self._cameras[picked[j].shard_id])
                else:
                    buf[j] = mirror_sample(field, picked[j].arrays[field][rows[j]])
            out[field] = buf
        if names.ARR_PATH_XY in out:
            out[names.ARR_PATH_IMAGE] = np.stack(
                [render_bev_path_image(p) for p in out.pop(names.ARR_PATH_XY)]
            )
        out[names.ARR_LABEL] = self.rows.label[positions]
        out[KEY_WEIGHT] = self.rows.weight[positions]
        out[KEY_INDEX] = positions
        return {k: torch.from_numpy(v) for k, v in out.items()}

    def _images(self, picked: list[_Chunk], rows: list[int], flips: list[bool]
                ) -> npt.NDArray[np.uint8]:
        """The batch's camera frames as RGB uint8, mirrored where flipped: copied from a
        raw chunk, or decoded from a source chunk's stored files (``store.frames``)."""
        cam = self._cameras[picked[0].shard_id]
        buf = np.empty((len(rows), cam.height_px, cam.width_px, 3), dtype=np.uint8)
        forked = get_worker_info() is not None  # a DataLoader worker process
        for j, (chunk, row, flip) in enumerate(zip(picked, rows, flips, strict=True)):
            stored = chunk.arrays[names.ARR_IMAGE]
            if stored.dtype == object:
                self._decode(chunk, row, buf[j], flip=flip, forked=forked)
            elif flip:
                buf[j] = mirror_sample(names.ARR_IMAGE, stored[row])
            else:
                buf[j] = stored[row]
        return buf

    def _decode(self, chunk: _Chunk, row: int, out: npt.NDArray[np.uint8], *, flip: bool,
                forked: bool = False) -> npt.NDArray[np.uint8]:
        """``decode_frame`` of the chunk's stored frame at chunk row ``row``; where it does
        not decode, a DatasetError naming its shard and row."""
        try:
            return decode_frame(chunk.arrays[names.ARR_IMAGE][row], out, flip=flip,
                                forked=forked)
        except ValueError as err:
            k = int(np.flatnonzero(chunk.local == row)[0])
            shard = self.rows.shards[chunk.shard_id]
            raise damaged_frame(shard_path(self.dataset, shard),
                                int(self.rows.row[chunk.positions[k]]), err) from None

    def _normalised_images(self, picked: list[_Chunk], rows: list[int], flips: list[bool]
                           ) -> npt.NDArray[np.float32]:
        """The batch's camera frames normalised, (B,3,H,W) float32, as ``normalise_batch``
        would normalise ``_images``' uint8 batch (the same floats): each frame, decoded
        into (or mirrored into) one scratch frame or read where it lies in a raw chunk, is
        normalised straight into the batch while it is in the cache, with no uint8 batch
        between. In this process only (a loader thread, not a forked worker)."""
        import cv2

        cam = self._cameras[picked[0].shard_id]
        h, w = cam.height_px, cam.width_px
        out = np.empty((len(rows), 3, h, w), dtype=np.float32)
        scratch = np.empty((h, w, 3), dtype=np.uint8)
        normalise = frame_normaliser()
        for j, (chunk, row, flip) in enumerate(zip(picked, rows, flips, strict=True)):
            stored = chunk.arrays[names.ARR_IMAGE]
            frame: npt.NDArray[np.uint8]
            if stored.dtype == object:
                frame = self._decode(chunk, row, scratch, flip=flip)
            else:
                frame = stored[row]
                if frame.shape != scratch.shape:  # as the uint8 batch's copy would refuse
                    raise ValueError(f"a stored frame of shape {frame.shape}, expected "
                                     f"{scratch.shape}")
                if flip:
                    frame = np.asarray(cv2.flip(frame, 1, dst=scratch), dtype=np.uint8)
            normalise(np.ascontiguousarray(frame), out[j])
        return out

    def _fused(self) -> bool:
        """Whether the frames are normalised as they are gathered: the stream normalises,
        with no jitter (which works on the un-normalised planes), in this process."""
        return (self.normalise and self.jitter is None and names.ARR_IMAGE in self.fields
                and get_worker_info() is None)

    def __iter__(self) -> Iterator[Batch]:
        epoch = self.epoch
        self.epoch += 1
        info = get_worker_info()
        worker, n_workers = (info.id, info.num_workers) if info is not None else (0, 1)
        if info is not None:  # a worker process holds a cache of its own: share the budget
            self.cache.max_bytes = self._cache_bytes // max(n_workers, 1)
        return self.batches(epoch, worker, n_workers)

    def batches(self, epoch: int, worker: int, n_workers: int) -> Iterator[Batch]:
        """One loader worker's batches of ``epoch``: with a uniform shuffle its stride of
        the epoch's batches, else its stride of the epoch's chunk order."""
        part = unit_slice(self.ranks, worker, n_workers)
        rng = np.random.default_rng([self.seed, epoch, part.start])
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        if self.shuffle and self.order == "uniform":
            yield from self._uniform(epoch, part, gen)
            return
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

    def _uniform(self, epoch: int, part: slice, gen: torch.Generator) -> Iterator[Batch]:
        """Every split row once, in a uniformly random order (the same for every worker
        and rank), cut into batches; this worker sends its stride of them, so the loader's
        round-robin delivers the epoch's order. Rows are gathered from whole chunks kept in
        the bounded ``cache``, each read once while it fits."""
        order = np.random.default_rng([self.seed, epoch, _UNIFORM]).permutation(len(self.rows))
        starts = range(0, len(order), self.batch_size)[part]
        for lo in starts:
            positions = order[lo : lo + self.batch_size]
            units = self._unit_of[positions]
            chunks = {int(u): self.cache.get(int(u), self.units[int(u)], self._read_chunk)
                      for u in np.unique(units)}
            fused = self._fused()
            batch = self._gather(chunks, units, self._item_of[positions], fused)
            yield (normalise_batch(batch, self.jitter, gen, image_done=fused)
                   if self.normalise else batch)

    def _send(self, chunks: dict[int, _Chunk], pending: npt.NDArray[np.int64],
              gen: torch.Generator) -> Iterator[Batch]:
        for lo in range(0, len(pending), self.batch_size):
            part = pending[lo : lo + self.batch_size]
            fused = self._fused()
            batch = self._gather(chunks, part[:, 0], part[:, 1], fused)
            yield (normalise_batch(batch, self.jitter, gen, image_done=fused)
                   if self.normalise else batch)


class ChunkCache:
    """Decoded chunks by unit, least recently used first out once they pass ``max_bytes``;
    shared by the loader's threads (a chunk two threads miss at once is read twice)."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.bytes = 0
        self.reads = 0
        self._chunks: OrderedDict[int, _Chunk] = OrderedDict()
        self._lock = threading.Lock()

    def __getstate__(self) -> dict[str, Any]:  # a copy for a worker process starts empty
        return {"max_bytes": self.max_bytes}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["max_bytes"])  # type: ignore[misc]

    def get(self, key: int, unit: ChunkUnit, read: Callable[[ChunkUnit], _Chunk]) -> _Chunk:
        with self._lock:
            found = self._chunks.get(key)
            if found is not None:
                self._chunks.move_to_end(key)
                return found
        chunk = read(unit)
        size = sum(a.nbytes for a in chunk.arrays.values())
        with self._lock:
            self.reads += 1
            if key not in self._chunks:
                self._chunks[key] = chunk
                self.bytes += size
            while self.bytes > self.max_bytes and len(self._chunks) > 1:
                _, old = self._chunks.popitem(last=False)
                self.bytes -= sum(a.nbytes for a in old.arrays.values())
        return chunk


@dataclass(frozen=True)
class _Chunk:
    """A decoded chunk per field, with the chunk row and split position of each sample."""

    arrays: dict[str, np.ndarray]
    local: npt.NDArray[np.int64]
    positions: npt.NDArray[np.int64]
    shard_id: int
