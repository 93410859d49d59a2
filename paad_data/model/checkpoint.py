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
    unwrap,
)
from paad_data.model.network import PAAD
from paad_data.model.train_config import TrainConfig
from paad_data.render.bev import render_bev_path_image
from paad_data.store.atomic import check_output_file

CHECKPOINT_FORMAT = 1
# The top-level modules of PAAD, whose names start the keys of its state dicts.
_OUR_MODULES = ("image_cnn", "path_cnn", "lidar_vae", "fusion", "fusion_fc")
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
        text = " ".join(str(err).split())
        raise TrainingError(f"{path}: not a readable checkpoint ({type(err).__name__}: "
                            f"{text[:200]})") from err
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise TrainingError(f"{path}: {_what_it_is(state)}")
    return state


def _what_it_is(data: object) -> str:
    """Why ``data`` (a loaded file) is not a paad-data checkpoint, and what to give."""
    give = "give RUN_DIR/best.pt of a train run (it holds the weights and their config)"
    plain = unwrap(data)
    if plain is not None:
        keys = list(plain)
        if any(k.split(".")[0] in _OUR_MODULES for k in keys):
            return (f"a bare state dict of {len(keys)} tensors in paad-data's naming (e.g. "
                    f"{', '.join(keys[:2])}) without the config that rebuilds its model; {give}, "
                    "or save it with its TrainConfig by paad_data.model.checkpoint."
                    "save_checkpoint")
        return (f"a bare state dict of {len(keys)} tensors (e.g. {', '.join(keys[:2])}) in "
                "no layout read here: neither a paad-data checkpoint nor one of the authors' "
                "(their trained PAAD, nets/paad.pth, is read as it is); " + give)
    if isinstance(data, dict) and "format" in data:
        return (f"checkpoint format {data['format']!r}; this paad-data reads format "
                f"{CHECKPOINT_FORMAT}: {give}")
    if isinstance(data, dict):
        return (f"a dict (keys {', '.join(map(str, list(data)[:4]))}), not a paad-data "
                f"checkpoint; {give}")
    return f"a saved {type(data).__name__}, not a paad-data checkpoint; {give}"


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
        load_own_state(model, raw.get("model"), path, "its weights do not fit its config")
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
    load_own_state(model, raw.get("model"), path, "a paad-data checkpoint of another "
                   f"network ({theirs.arch}, {','.join(theirs.modalities)})")
    return "paad-data"


def load_own_state(model: PAAD, state: object, path: Path, what: str) -> None:
    """Load a paad-data checkpoint's ``state`` into ``model``, or raise one
    ``TrainingError`` line: ``path``, ``what`` is wrong, and the first keys that are
    missing, unexpected or of another shape (a file edited or saved for another config)."""
    if not isinstance(state, Mapping) or not all(
            isinstance(v, torch.Tensor) for v in state.values()):
        raise TrainingError(f"{path}: {what}: its 'model' entry is not a state dict of "
                            "tensors; give the best.pt or last.pt a train run wrote")
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [str(k) for k in state if k not in own]
    wrong = [f"{k} {_shape(state[k])} in the file, {_shape(v)} in the model"
             for k, v in own.items() if k in state and state[k].shape != v.shape]
    if missing or unexpected or wrong:
        parts = [f"{len(keys)} {kind} (first: {'; '.join(keys[:3])})" for keys, kind in
                 ((wrong, "of another shape"), (missing, "missing"),
                  (unexpected, "unexpected")) if keys]
        raise TrainingError(f"{path}: {what}: {', '.join(parts)}; give the "
                            "checkpoint its train run wrote, unedited")
    try:
        model.load_state_dict(state)
    except RuntimeError as err:  # what the key check above cannot see
        text = " ".join(str(err).split())
        raise TrainingError(f"{path}: {what}: {text[:300]}") from err


def _shape(tensor: torch.Tensor) -> str:
    return "(" + ", ".join(str(n) for n in tensor.shape) + ")"


def export_checkpoint(checkpoint: Path, out: Path, layout: str = "reference") -> Path:
    """Write the model of a paad-data ``checkpoint`` to ``out`` in the authors' ``layout``
    (only ``reference``: their trained-PAAD state dict, for their test script and ROS
    node)."""
    if layout != "reference":
        raise TrainingError(f"layout {layout!r}: only reference (the authors' trained PAAD "
                            "state dict) can be written")
    check_output_file(out, example="paad.pth")
    model, _ = load_checkpoint(checkpoint)
    try:
        return save_reference(model, out)
    except TrainingError as err:
        raise TrainingError(f"{checkpoint}: {err}") from err


# Each input's shape after the batch axis, as the shards hold it.
_SHAPES: dict[str, tuple[int, ...]] = {
    names.ARR_PATH_IMAGE: (names.PATH_IMAGE_H, names.IMAGE_W),
    names.ARR_IMAGE: (names.IMAGE_H, names.IMAGE_W, 3),
    names.ARR_LIDAR: (names.N_LIDAR_BEAMS,),
}


def _check_shapes(tensors: Mapping[str, torch.Tensor]) -> None:
    """TrainingError naming the first input whose shape is not (B, the shard's shape), or
    whose batch size differs from the others'."""
    sizes = set()
    for key, tensor in tensors.items():
        want = _SHAPES[key]
        got = tuple(tensor.shape)
        if got[1:] != want or len(got) != len(want) + 1:
            shown = " x ".join(map(str, want))
            raise TrainingError(f"predict: {key!r} has shape {got}, expected (B, "
                                f"{', '.join(map(str, want))}): B samples of {shown}")
        sizes.add(got[0])
    if len(sizes) > 1:
        raise TrainingError(f"predict: the inputs hold different numbers of samples "
                            f"({', '.join(f'{k} {t.shape[0]}' for k, t in tensors.items())})")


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
    _check_shapes(tensors)
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    with torch.inference_mode():
        logits = model(prepare(tensors, device)).logits
    model.train(was_training)
    return torch.sigmoid(logits.float()).cpu().numpy()
