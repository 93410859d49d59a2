"""Which chunk of which shard each split row reads from, and which arrays a model needs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.store.splits import SplitRows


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
