"""A small learnable PAAD dataset, written with the extractor's own shard writer and index
builder, so the trainer is tested on shards exactly like extracted ones.

Anomalous samples have a plan bending strongly to one side and LiDAR returns close ahead;
the first failure step grows with the obstacle's distance. Normal samples drive straight on
with open LiDAR. A model that learns reaches a PR-AUC near 1; shuffled labels do not.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from paad_data import names
from paad_data.render import render_path_image
from paad_data.store.frames import encode_frame
from paad_data.store.index import write_index
from paad_data.store.install import write_shard
from paad_data.store.layout import index_path, split_dir

TICK_NS = 333_333_333
DAYS = ("2020-09-01", "2020-09-02", "2020-09-03", "2020-09-04")


@dataclass(frozen=True)
class TinyDataset:
    root: Path
    splits: Path  # the default split folder (train: the first days, test: the last)


def _samples(rng: np.random.Generator, n: int, rate: float) -> dict[str, np.ndarray]:
    anomalous = rng.random(n) < rate
    x = np.arange(1, names.N_PATH_POINTS + 1, dtype=np.float32) * 0.2
    curve = rng.normal(0.0, 0.04, n).astype(np.float32)
    side = np.where(rng.random(n) < 0.5, -1.0, 1.0).astype(np.float32)
    curve = np.where(anomalous, side * rng.uniform(0.5, 0.9, n).astype(np.float32), curve)
    path_xy = np.stack([np.broadcast_to(x, (n, x.size)), curve[:, None] * x**2], axis=-1)
    path_xy[rng.random(n) < 0.2, -2:] = np.nan  # some plans end early
    lidar = rng.uniform(1.2, 3.0, (n, names.N_LIDAR_BEAMS)).astype(np.float32)
    near_m = rng.uniform(0.15, 0.6, n).astype(np.float32)
    ahead = slice(names.N_LIDAR_BEAMS // 2 - 120, names.N_LIDAR_BEAMS // 2 + 120)
    lidar[anomalous, ahead] = near_m[anomalous, None]
    first = np.where(anomalous, np.clip((near_m - 0.15) / 0.05, 0, 9).astype(np.int8), -1)
    steps = np.arange(names.HORIZON)
    label = (anomalous[:, None] & (steps[None, :] >= first[:, None])).astype(np.uint8)
    colour = rng.integers(40, 200, (n, 1, 1, 3))
    rows = np.arange(names.IMAGE_H).reshape(1, -1, 1, 1) // 8
    image = np.clip(colour + rows, 0, 255).astype(np.uint8)
    image = np.broadcast_to(image, (n, names.IMAGE_H, names.IMAGE_W, 3)).copy()
    image[:, :, : names.IMAGE_W // 4] //= 2  # a left-right asymmetry, so flips are visible
    path_image = np.stack([render_path_image(p) for p in path_xy])
    return {
        names.ARR_IMAGE: image, names.ARR_PATH_IMAGE: path_image,
        names.ARR_PATH_XY: path_xy.astype(np.float32), names.ARR_LIDAR: lidar,
        names.ARR_LABEL: label, "anomalous": anomalous, "first": first,
    }


def write_tiny_dataset(
    root: Path,
    *,
    days: tuple[str, ...] = DAYS,
    per_day: int = 70,
    rate: float = 0.25,
    chunk: int = 32,
    seed: int = 0,
    test_days: int = 1,
    shuffle_train_labels: bool = False,
    image: str = "raw",
) -> TinyDataset:
    """Write one shard per day (``per_day`` samples), the index and a paad-balanced split.

    ``shuffle_train_labels``: the control, a dataset without signal on the training days:
    their label rows (and so which samples are anomalous, and mirrored by the split) are
    permuted across every training sample before anything is written; the test days keep
    their true labels. ``image="source"``: the frames stored as JPEG files (quality 90),
    as a source dataset stores a recording's JPEGs.
    """
    rng = np.random.default_rng(seed)
    per_day_data = [_samples(rng, per_day, rate) for _ in days]
    if shuffle_train_labels:
        train = per_day_data[: len(days) - test_days]
        pooled = {k: np.concatenate([d[k] for d in train]) for k in
                  (names.ARR_LABEL, "anomalous", "first")}
        perm = np.random.default_rng([seed, 7]).permutation(len(pooled["anomalous"]))
        for i, data in enumerate(train):
            part = perm[i * per_day : (i + 1) * per_day]
            for key, values in pooled.items():
                data[key] = values[part]
    for d, day in enumerate(days):
        data = per_day_data[d]
        shard = f"rec-{day}"
        start_ns = 1_598_918_400_000_000_000 + d * 86_400_000_000_000
        stamps = start_ns + np.arange(per_day, dtype=np.int64) * TICK_NS
        arrays = {k: data[k] for k in names.SHARD_ARRAYS if k in data}
        arrays[names.ARR_STAMP] = stamps
        if image == "source":
            files = np.empty(per_day, dtype=object)
            files[:] = [encode_frame(f, "jpeg", 90) for f in arrays[names.ARR_IMAGE]]
            arrays[names.ARR_IMAGE] = files
        write_shard(root, shard, arrays, {
            names.ATTR_DAY: day, names.ATTR_START_NS: int(start_ns),
            names.ATTR_N_SAMPLES: per_day, names.ATTR_RECORDING: {"name": shard},
        }, chunk_samples=chunk)
    write_index(root)
    table = pq.read_table(index_path(root))
    splits = split_dir(root)
    write_split(splits, table, train_days=days[:-test_days], test_days=days[-test_days:])
    return TinyDataset(root, splits)


def _index_table(rows: list[dict[str, object]]) -> pa.Table:
    types = {
        names.COL_SHARD: pa.string(), names.COL_ROW: pa.int64(), names.COL_STAMP: pa.int64(),
        names.COL_RECORDING: pa.string(), names.COL_DAY: pa.string(),
        names.COL_ANOMALOUS: pa.bool_(), names.COL_FIRST_FAILURE: pa.int8(),
        names.COL_RECORDING_START: pa.int64(),
    }
    return pa.table({c: pa.array([r[c] for r in rows], types[c]) for c in names.INDEX_COLUMNS})


def write_split(
    folder: Path, index: pa.Table, *, train_days: tuple[str, ...], test_days: tuple[str, ...]
) -> None:
    """A split by day: train holds every anomaly twice (the second mirrored), test is untouched."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = index.to_pylist()
    plain = [r for r in rows if r[names.COL_DAY] in train_days]
    mirrored = [r for r in plain if r[names.COL_ANOMALOUS]]
    train = plain + mirrored
    flips = [False] * len(plain) + [True] * len(mirrored)
    test = [r for r in rows if r[names.COL_DAY] in test_days]
    for name, part, flip in ((names.SPLIT_TRAIN, train, flips),
                             (names.SPLIT_TEST, test, [False] * len(test))):
        table = _index_table(part)
        table = table.append_column(names.COL_FLIP, pa.array(flip, pa.bool_()))
        table = table.append_column(
            names.COL_WEIGHT, pa.array(np.ones(len(part), np.float32), pa.float32())
        )
        pq.write_table(table, folder / f"{name}.parquet")
    (folder / names.SPLIT_SUMMARY_FILE).write_text(
        json.dumps({"train_days": list(train_days), "test_days": list(test_days)}),
        encoding="utf-8",
    )


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> TinyDataset:
    """Four days of 70 samples, chunks of 32 (so the last chunk of a shard is partial)."""
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny") / "dataset")


@pytest.fixture(scope="session")
def shuffled_tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> TinyDataset:
    """``tiny_dataset`` with its training labels shuffled before the split: the control."""
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny-shuffled") / "dataset",
                              shuffle_train_labels=True)


@pytest.fixture(scope="session")
def tiny_source_dataset(tmp_path_factory: pytest.TempPathFactory) -> TinyDataset:
    """``tiny_dataset`` with its frames stored as JPEG files (a source dataset)."""
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny-source") / "dataset",
                              image="source")
