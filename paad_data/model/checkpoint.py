"""Checkpoints that rebuild their model alone (config and dataset path inside), and the
``load_checkpoint`` / ``predict`` pair that evaluation and replay use."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from paad_data import names
from paad_data.errors import TrainingError
from paad_data.model.augment import prepare
from paad_data.model.network import PAAD
from paad_data.model.train_config import TrainConfig
from paad_data.render.bev import render_bev_path_image

CHECKPOINT_FORMAT = 1


def save_checkpoint(path: Path, model: PAAD, config: TrainConfig, *, epoch: int,
                    metrics: dict[str, Any], extra: dict[str, Any] | None = None) -> Path:
    """Write atomically: a checkpoint is either whole or absent."""
    state = {
        "format": CHECKPOINT_FORMAT,
        "config": config.to_dict(),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "epoch": epoch,
        "metrics": metrics,
        **(extra or {}),
    }
    tmp = path.with_name(f"{names.TMP_PREFIX}{path.name}")
    torch.save(state, tmp)
    tmp.replace(path)
    return path


def read_checkpoint(path: Path) -> dict[str, Any]:
    """The raw checkpoint dict, with a clear error for a missing or foreign file."""
    if not path.is_file():
        raise TrainingError(f"{path}: no such checkpoint; give RUN_DIR/best.pt of a train run")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:
        raise TrainingError(f"{path}: not a readable checkpoint: {err}") from err
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise TrainingError(f"{path}: not a paad-data checkpoint (format {CHECKPOINT_FORMAT})")
    return state


def load_checkpoint(path: Path, device: str | torch.device = "cpu") -> tuple[PAAD, TrainConfig]:
    """The trained model (in eval mode, on ``device``) and the config it was trained with;
    ``config.dataset`` is the dataset it was trained on."""
    state = read_checkpoint(path)
    config = TrainConfig.from_dict(state["config"])
    model = PAAD(config.model)
    model.load_state_dict(state["model"])
    model.to(torch.device(device))
    model.eval()
    return model, config


def predict(
    model: PAAD, batch: Mapping[str, npt.ArrayLike | torch.Tensor]
) -> npt.NDArray[np.float32]:
    """Failure probabilities (B, T) for a batch of raw arrays as the shards hold them:
    ``path_image`` (B,128,320) uint8 (or ``path_xy`` (B,9,2) for a BEV model), and for the
    model's modalities ``image`` (B,240,320,3) uint8 RGB and ``lidar`` (B,1081) metres."""
    config = model.config
    tensors: dict[str, torch.Tensor] = {}
    if config.path_view == "bev" and names.ARR_PATH_XY in batch:
        xy = np.asarray(batch[names.ARR_PATH_XY])
        tensors[names.ARR_PATH_IMAGE] = torch.from_numpy(
            np.stack([render_bev_path_image(p) for p in xy]))
    keys = [names.ARR_PATH_IMAGE]
    keys += [names.ARR_IMAGE] if "camera" in config.modalities else []
    keys += [names.ARR_LIDAR] if "lidar" in config.modalities else []
    for key in keys:
        if key in tensors:
            continue
        if key not in batch:
            raise TrainingError(f"predict: the batch lacks {key!r}, which this model reads")
        tensors[key] = torch.as_tensor(np.asarray(batch[key]))
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    with torch.inference_mode():
        logits = model(prepare(tensors, device)).logits
    model.train(was_training)
    return torch.sigmoid(logits.float()).cpu().numpy()
