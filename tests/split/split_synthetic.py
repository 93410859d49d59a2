"""A small synthetic dataset written straight in the dataset format (common.md, names.py):
one Zarr v3 group per recording, dataset.json, and index.parquet written last.

It stands in for the extractor's output in the split and validate tests. Labels come from
failure ticks as extraction builds them: step j of datapoint t is 1 when a failure starts
at or before t + j (and at or after t), so labels are monotone along the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

import paad_data
from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.render import render_path_image
from paad_data.store.index import write_index
from paad_data.store.install import write_shard
from paad_data.store.layout import index_path

TICK_NS = 333_333_333  # 3 Hz
DAY_NS = 86_400 * 1_000_000_000
EPOCH_2021_06_01_NS = 1_622_505_600 * 1_000_000_000
SEVEN_DAYS = tuple(f"2021-06-0{d}" for d in range(1, 8))


@dataclass
class SynthDataset:
    root: Path
    shards: list[str] = field(default_factory=list)
    day_of_shard: dict[str, str] = field(default_factory=dict)  # the UTC day, or the override
    index: pa.Table | None = None


def smooth_paths(rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n, 9, 2)`` float32 plans: a random gentle curve 0.2 m apart, some ending early."""
    x = np.arange(1, names.N_PATH_POINTS + 1, dtype=np.float64) * 0.2
    curve = rng.normal(0.0, 0.1, (n, 1)) * x**2 + rng.normal(0.0, 0.08, (n, 1)) * x
    xy = np.stack([np.broadcast_to(x, (n, x.size)), curve], axis=-1).astype(np.float32)
    ends = rng.integers(6, names.N_PATH_POINTS + 1, n)  # points nearer than 0.9 m lie below view
    xy[np.arange(names.N_PATH_POINTS)[None, :] >= ends[:, None]] = np.nan
    return xy


def failure_labels(failure: np.ndarray, n: int) -> np.ndarray:
    """``(n, HORIZON)`` uint8: 1 where a failure tick lies in ``[t, t + j]``."""
    padded = np.concatenate([failure[: n + names.HORIZON], np.zeros(names.HORIZON, bool)])
    cum = np.concatenate([[0], np.cumsum(padded)])
    t = np.arange(n)[:, None]
    j = np.arange(names.HORIZON)[None, :]
    return ((cum[t + j + 1] - cum[t]) > 0).astype(np.uint8)


def build_dataset(
    root: Path,
    *,
    days: tuple[str, ...] = SEVEN_DAYS,
    samples: int = 48,
    failure_rate: float = 0.011,
    chunk: int = 32,
    seed: int = 0,
    start_hour_utc: int = 14,
    overrides: dict[str, str] | None = None,
) -> SynthDataset:
    """Write 1-2 recordings per day of ``samples`` datapoints each (about 10 % anomalous).

    ``overrides`` maps recording names (``rec-<day>-<i>.bag``) to the day that the config's
    ``[days]`` gives them; each shard stores that config, as extraction does.
    """
    rng = np.random.default_rng(seed)
    overrides = overrides or {}
    config = ExtractConfig(days=dict(overrides))
    out = SynthDataset(root=root)
    base = np.datetime64("2021-06-01", "D")
    for day in days:
        offset_days = int((np.datetime64(day, "D") - base).astype(int))
        for i in range(int(rng.integers(1, 3))):
            recording = f"rec-{day}-{i}.bag"
            shard = f"{day}-{i}"
            start_ns = (EPOCH_2021_06_01_NS + offset_days * DAY_NS
                        + (start_hour_utc + 3 * i) * 3_600_000_000_000)
            failure = rng.random(samples + names.HORIZON) < failure_rate
            label = failure_labels(failure, samples)
            path_xy = smooth_paths(rng, samples)
            arrays = {
                names.ARR_IMAGE: np.zeros((samples, names.IMAGE_H, names.IMAGE_W, 3), np.uint8),
                names.ARR_PATH_IMAGE: np.stack([render_path_image(p) for p in path_xy]),
                names.ARR_PATH_XY: path_xy,
                names.ARR_LIDAR: rng.uniform(0.1, 8.0, (samples, names.N_LIDAR_BEAMS))
                .astype(np.float32),
                names.ARR_LABEL: label,
                names.ARR_STAMP: start_ns + np.arange(samples, dtype=np.int64) * TICK_NS,
            }
            arrays[names.ARR_IMAGE][:, :, : names.IMAGE_W // 3, 0] = 200  # left-right asymmetry
            shard_day = overrides.get(recording, day)
            attrs = {
                names.ATTR_RECORDING: {"path": f"/data/{recording}", "name": recording,
                                       "size": 1000, "sha256": "0" * 64},
                names.ATTR_DAY: shard_day,
                names.ATTR_START_NS: start_ns,
                names.ATTR_TOPICS: {},
                names.ATTR_CONFIG: config.to_dict(),
                names.ATTR_VERSION: paad_data.__version__,
                names.ATTR_DROPS: {},
                names.ATTR_SKIPS: {},
                names.ATTR_N_SAMPLES: samples,
                names.ATTR_CONFIG_HASH: config.sha256(),
            }
            write_shard(root, shard, arrays, attrs, chunk_samples=chunk)
            out.shards.append(shard)
            out.day_of_shard[shard] = shard_day
    write_index(root)
    out.shards.sort()
    out.index = pq.read_table(index_path(root))
    return out
