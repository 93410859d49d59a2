"""The training run's settings, stored in config.json and in every checkpoint."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from paad_data.model.loss import DEFAULT_ALPHA
from paad_data.model.network import ModelConfig

DEFAULT_EPOCHS = 20


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``paad-data train`` was asked for (after device and backbone resolution).

    ``shuffle_labels`` permutes the training labels across rows: a control run, which
    must stay near the base rate if the data carry no leak.
    """

    dataset: Path
    split: Path  # the split folder: train.parquet, test.parquet, [val.parquet]
    model: ModelConfig = field(default_factory=ModelConfig)
    epochs: int = DEFAULT_EPOCHS
    device: str = "auto"
    seed: int = 0
    backbone_weights: Path | None = None
    batch_size: int = 16
    lr: float = 5e-4
    weight_decay: float = 1.5e-4
    alpha: float = DEFAULT_ALPHA
    workers: int | None = None  # None: default_workers(device)
    jitter: bool = True
    shuffle_labels: bool = False
    loader: str = "auto"  # loader workers: threads, processes, auto (threads on CPU)
    buffer_samples: int = 512

    def to_dict(self) -> dict[str, Any]:
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        data["model"] = self.model.to_dict()
        for key in ("dataset", "split", "backbone_weights"):
            data[key] = None if data[key] is None else str(data[key])
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        values = dict(data)
        values["model"] = ModelConfig.from_dict(values["model"])
        for key in ("dataset", "split", "backbone_weights"):
            values[key] = None if values.get(key) is None else Path(values[key])
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in known})
