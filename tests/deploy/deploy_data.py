"""The deploy tests' field and models: recordings written by ``paad_data.synth``, extracted
and split by day by the library; checkpoints of untrained models of any ``ModelConfig``
variant, trained "on" that dataset so that their sidecars carry its extraction config."""

from __future__ import annotations

import dataclasses
import itertools
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from paad_data import names
from paad_data.extraction.run import extract
from paad_data.splitting.run import SplitRequest, split_dataset
from paad_data.store.layout import open_shard
from paad_data.synth import Knobs, day_date, write_recording

KNOBS = Knobs(failure_every_s=5.0, weediness=0.9, draft_camera=True)


@dataclass(frozen=True)
class Field:
    root: Path
    recordings: list[Path]
    dataset: Path
    split: Path  # the split folder
    test_recording: Path  # the recording of the test day
    minutes: float


def build_field(root: Path, minutes: float = 0.42) -> Field:
    recordings = [write_recording(root / "rec" / f"day{d}.bag", fmt="bag", seed=5,
                                  minutes=minutes, day_index=d, knobs=KNOBS)
                  for d in range(2)]
    dataset = root / "dataset"
    extract(recordings, dataset)
    test_day = day_date(1).isoformat()
    split = split_dataset(dataset, SplitRequest(test_days=(test_day,))).folder
    return Field(root, recordings, dataset, split, recordings[1], minutes)


def split_arrays(field: Field, limit: int | None = None) -> dict[str, np.ndarray]:
    """The test split's raw arrays as the model takes them (every row, or ``limit`` rows
    spread over the split): as the shards hold them, the stored frames decoded."""
    from paad_data.store.frames import frame_of

    table = pq.read_table(field.split / f"{names.SPLIT_TEST}.parquet").to_pylist()
    if limit is not None and len(table) > limit:
        table = [table[i] for i in np.linspace(0, len(table) - 1, limit).astype(int)]
    out: dict[str, list[np.ndarray]] = {}
    groups = {}
    for row in table:
        shard = row[names.COL_SHARD]
        if shard not in groups:
            groups[shard] = open_shard(field.dataset, shard)
        for key in (names.ARR_IMAGE, names.ARR_PATH_IMAGE, names.ARR_PATH_XY, names.ARR_LIDAR):
            value = groups[shard][key][row[names.COL_ROW]]
            out.setdefault(key, []).append(frame_of(value) if key == names.ARR_IMAGE
                                           else np.asarray(value))
    return {k: np.stack(v) for k, v in out.items()}


# -- the model variants a ModelConfig offers, found from its fields -------------------
def model_axes() -> dict[str, tuple[Any, ...]]:
    """Every field of ``ModelConfig`` whose type is a Literal, with its values, and the
    modality sets (non-empty subsets of ``network.MODALITIES``)."""
    from paad_data.model import network

    hints = typing.get_type_hints(network.ModelConfig, vars(network))
    axes: dict[str, tuple[Any, ...]] = {}
    for f in dataclasses.fields(network.ModelConfig):
        if typing.get_origin(hints[f.name]) is typing.Literal:
            axes[f.name] = typing.get_args(hints[f.name])
    mods = tuple(network.MODALITIES)
    axes["modalities"] = tuple(c for r in range(len(mods), 0, -1)
                               for c in itertools.combinations(mods, r))
    return axes


def model_variants() -> list[dict[str, Any]]:
    """Every combination of the axes, but fusion settings only where two modalities are
    fused (a one-modality model has no fusion module)."""
    from paad_data.model import network

    axes = model_axes()
    keys = list(axes)
    default = network.ModelConfig()
    out = []
    for values in itertools.product(*(axes[k] for k in keys)):
        variant = dict(zip(keys, values, strict=True))
        if (len(variant["modalities"]) < 2 and "fusion" in variant
                and variant["fusion"] != default.fusion):
            continue
        out.append(variant)
    return out


def variant_id(variant: dict[str, Any]) -> str:
    return "-".join("+".join(v) if isinstance(v, tuple) else str(v) for v in variant.values())


def is_heavy(variant: dict[str, Any]) -> bool:
    """A variant with a ResNet-sized image trunk (anything but the tiny CNN)."""
    return "camera" in variant["modalities"] and "tiny" not in variant.values()


def save_model(root: Path, field: Field, variant: dict[str, Any], seed: int = 0) -> Path:
    """A checkpoint of an untrained model of ``variant``, as trained on the field."""
    import torch

    from paad_data.model.checkpoint import save_checkpoint
    from paad_data.model.network import PAAD, ModelConfig
    from paad_data.model.train_config import TrainConfig

    torch.manual_seed(seed)
    config = TrainConfig(dataset=field.dataset, split=field.split, model=ModelConfig(**variant))
    model = PAAD(config.model)
    with torch.no_grad():  # random BatchNorm statistics, so they are exercised too
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm2d):
                module.running_mean.uniform_(-0.2, 0.2)
                module.running_var.uniform_(0.5, 2.0)
    root.mkdir(parents=True, exist_ok=True)
    return save_checkpoint(root / "best.pt", model, config, epoch=1, metrics={})


def needs_deploy() -> None:
    pytest.importorskip("onnx", reason="onnx is not installed (pip install 'paad-data[deploy]')")
    pytest.importorskip("onnxruntime",
                        reason="onnxruntime is not installed (pip install 'paad-data[deploy]')")
