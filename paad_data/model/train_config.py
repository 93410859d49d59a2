"""The training run's settings, stored in config.json and in every checkpoint, and the
recipes that fill them.

Recipes (PAAD-MODEL.md, "Loss and recipe"):
- ``paper``, the default for the paad architecture: Adam at 5e-4 with weight decay 1.5e-4,
  batch 16, 50 epochs, alpha = 0.01 x batches per epoch on the BCE summed over the steps,
  the trunk and ``conv`` frozen with their BatchNorm statistics updating, as in the
  reference; float32 (mixed precision only when asked, and only for training).
- ``scratch``, the default for the variants (``resnet18-1x1``, ``tiny``): the same optimiser
  and batch, 20 epochs, nothing frozen, alpha = 10 on the summed BCE (100 on the BCE
  averaged over the 10 steps, this trainer's earlier default).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from paad_data.model.loss import BceReduction
from paad_data.model.network import ModelConfig


@dataclass(frozen=True)
class Recipe:
    name: str
    epochs: int
    lr: float
    weight_decay: float
    batch_size: int
    alpha: float | None  # None: the reference's 0.01 x batches per training epoch
    freeze_backbone: bool
    bn_frozen: bool


RECIPES = {
    "paper": Recipe("paper", epochs=50, lr=5e-4, weight_decay=1.5e-4, batch_size=16,
                    alpha=None, freeze_backbone=True, bn_frozen=False),
    "scratch": Recipe("scratch", epochs=20, lr=5e-4, weight_decay=1.5e-4, batch_size=16,
                      alpha=10.0, freeze_backbone=False, bn_frozen=False),
}
DEFAULT_EPOCHS = RECIPES["paper"].epochs


def default_recipe(arch: str) -> str:
    """The paper's recipe for its architecture; training from scratch for the variants."""
    return "paper" if arch == "paad" else "scratch"


def _paper_model() -> ModelConfig:
    return ModelConfig(freeze_backbone=True)


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``paad-data train`` was asked for (after device and recipe resolution).

    The defaults are the paper's recipe on the paad architecture. ``alpha`` None is the
    reference's 0.01 x batches per epoch, resolved when training starts (config.json and
    the checkpoints hold the number used).
    """

    dataset: Path
    split: Path  # the split folder: train.parquet, test.parquet, [val.parquet]
    model: ModelConfig = field(default_factory=_paper_model)
    recipe: str = "paper"
    epochs: int = DEFAULT_EPOCHS
    device: str = "auto"
    seed: int = 0
    backbone_weights: Path | None = None
    init_from: Path | None = None  # the authors' row-following or PAAD file, or a checkpoint
    batch_size: int = 16
    lr: float = 5e-4
    weight_decay: float = 1.5e-4
    alpha: float | None = None
    bce_reduction: BceReduction = "sum"
    amp: bool = False  # bf16 autocast in training on CUDA; evaluation is always float32
    workers: int | None = None  # None: default_workers(device)
    jitter: bool = True
    loader: str = "auto"  # loader workers: threads, processes, auto (threads on CPU)
    buffer_samples: int = 512  # the rows mixed across chunks, with shuffle = "chunks"
    shuffle: str = "uniform"  # "uniform" (every row in random order) or "chunks"
    cache_mb: int = 4096  # decoded chunks kept in memory by the uniform shuffle
    # The URL ``dataset`` is a local copy of (s3://...), where trained from one: what the
    # run records for evaluate and replay, the copy being gone after the run.
    dataset_url: str | None = None

    @classmethod
    def from_recipe(cls, name: str, *, dataset: Path, split: Path,
                    model: ModelConfig | None = None, **overrides: Any) -> TrainConfig:
        """The recipe's settings for ``model`` (its freezing too), then ``overrides``."""
        recipe = RECIPES[name]
        model = model or ModelConfig()
        model = dataclasses.replace(model, freeze_backbone=recipe.freeze_backbone,
                                    bn_frozen=recipe.bn_frozen)
        values: dict[str, Any] = {
            "recipe": name, "epochs": recipe.epochs, "lr": recipe.lr,
            "weight_decay": recipe.weight_decay, "batch_size": recipe.batch_size,
            "alpha": recipe.alpha, "bce_reduction": "sum",
        }
        return cls(dataset=dataset, split=split, model=model, **{**values, **overrides})

    def to_dict(self) -> dict[str, Any]:
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        data["model"] = self.model.to_dict()
        for key in ("dataset", "split", "backbone_weights", "init_from"):
            data[key] = None if data[key] is None else str(data[key])
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        values = dict(data)
        values["model"] = ModelConfig.from_dict(values["model"])
        for key in ("dataset", "split", "backbone_weights", "init_from"):
            values[key] = None if values.get(key) is None else Path(values[key])
        if "recipe" not in values:  # a run from before the recipes: alpha on the step mean
            values.update(recipe="scratch", bce_reduction="mean")
        values.setdefault("shuffle", "chunks")  # a run from before the uniform shuffle
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in known})
