"""Checkpoints that rebuild their model alone (config and dataset path inside), and the
``load_checkpoint`` / ``predict`` pair that evaluation and replay use.

``load_checkpoint`` also takes the authors' trained PAAD file (``nets/paad.pth``, the
reference layout of ``paad_data.model.layouts``); ``init_weights`` starts a model from
that, from the authors' row-following network, or from a paad-data checkpoint; and
``export_checkpoint`` writes a trained model in the authors' layout."""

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
from paad_data.model.layouts import (
    Layout,
    load_author_state,
    read_author_file,
    reference_config,
    save_reference,
)
from paad_data.model.network import PAAD
from paad_data.model.train_config import TrainConfig
from paad_data.render.bev import render_bev_path_image

CHECKPOINT_FORMAT = 1
# The dataset of a model loaded from the authors' file, which records none.
NO_DATASET = Path("(none recorded: the authors' checkpoint)")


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


def load_checkpoint(path: Path, device: str | torch.device = "cpu", *,
                    arch: str | None = None) -> tuple[PAAD, TrainConfig]:
    """The trained model (in eval mode, on ``device``) and the config it was trained with;
    ``config.dataset`` is the dataset it was trained on.

    ``path`` may also be the authors' trained PAAD state dict: the paad architecture is
    built for it and ``config.dataset`` is ``NO_DATASET``. ``arch``, if given, must be the
    architecture the file holds.
    """
    author = read_author_file(path) if path.is_file() else None
    if author is not None:
        state, layout = author
        if layout != "reference":
            raise TrainingError(f"{path}: the authors' row-following network (a trunk and "
                                "its heading head), not a trained PAAD: train from it instead")
        if arch not in (None, "paad"):
            raise TrainingError(f"{path}: the authors' trained PAAD holds the paad "
                                f"architecture, not {arch}")
        model = PAAD(reference_config())
        load_author_state(model, state, layout, str(path))
        config = TrainConfig(dataset=NO_DATASET, split=NO_DATASET, model=model.config)
    else:
        raw = read_checkpoint(path)
        config = TrainConfig.from_dict(raw["config"])
        if arch is not None and arch != config.model.arch:
            raise TrainingError(f"{path}: holds the {config.model.arch} architecture, not "
                                f"{arch}")
        model = PAAD(config.model)
        model.load_state_dict(raw["model"])
    model.to(torch.device(device))
    model.eval()
    return model, config


def init_weights(model: PAAD, path: Path) -> Layout | str:
    """Start ``model`` from ``path``: the authors' row-following checkpoint (trunk and
    ``conv``), the authors' trained PAAD, or a paad-data checkpoint of the same network.
    Returns which of them it was."""
    if not path.is_file():
        raise TrainingError(f"{path}: no such file to start the weights from")
    author = read_author_file(path)
    if author is not None:
        state, layout = author
        load_author_state(model, state, layout, str(path))
        return layout
    raw = read_checkpoint(path)
    theirs = TrainConfig.from_dict(raw["config"]).model
    try:
        model.load_state_dict(raw["model"])
    except RuntimeError as err:
        raise TrainingError(f"{path}: a paad-data checkpoint of another network ("
                            f"{theirs.arch}, {','.join(theirs.modalities)}): {err}") from err
    return "paad-data"


def export_checkpoint(checkpoint: Path, out: Path, layout: str = "reference") -> Path:
    """Write the model of a paad-data ``checkpoint`` to ``out`` in the authors' ``layout``
    (only ``reference``: their trained-PAAD state dict, for their test script and ROS
    node)."""
    if layout != "reference":
        raise TrainingError(f"layout {layout!r}: only reference (the authors' trained PAAD "
                            "state dict) can be written")
    model, _ = load_checkpoint(checkpoint)
    try:
        return save_reference(model, out)
    except TrainingError as err:
        raise TrainingError(f"{checkpoint}: {err}") from err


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
