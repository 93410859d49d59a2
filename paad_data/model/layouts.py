"""The authors' checkpoint layouts (PAAD-MODEL.md, "Checkpoint layouts"), both ways.

- ``reference``: the trained PAAD state dict of the authors' test script and ROS node
  (``nets/paad.pth``, 152 tensors: ``image_model.*``, ``traj_model.*``, ``lidar_model.*``,
  ``img_L_1``, ``traj_L_1``, ``mha``, ``fc_L_1``, ``fc_L_2``);
- ``row-following``: the authors' pretrained row-following network, ``{"state_dict": ...}``
  with the trunk as ``features.*``, ``conv.*`` and its own head (``fc.*``, ``reg.*``), which
  PAAD starts from.

Our ``arch = "paad"`` network holds the same tensors under its own module names; the tables
below rename them prefix by prefix, and nothing is left unnamed either way.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import torch

from paad_data.errors import TrainingError
from paad_data.model.network import PAAD, ModelConfig
from paad_data.model.resnet import TRUNK_INDEX
from paad_data.store.atomic import write_output

Layout = Literal["reference", "row-following"]
LAYOUTS: tuple[Layout, ...] = ("reference", "row-following")

_TRUNK = "image_cnn.backbone."
# (our prefix, the reference's prefix), for every tensor of the paad architecture.
REFERENCE_NAMES: tuple[tuple[str, str], ...] = (
    *((f"{_TRUNK}{name}.", f"image_model.features.0.{i}.") for name, i in TRUNK_INDEX.items()),
    ("image_cnn.conv.", "image_model.features.1."),
    ("image_cnn.reduce.0.", "image_model.conv_L_1."),
    ("image_cnn.fc.0.", "img_L_1."),
    ("path_cnn.conv.0.", "traj_model.conv_L_1."),
    ("path_cnn.conv.3.", "traj_model.conv_L_2."),
    ("path_cnn.conv.6.", "traj_model.conv_L_3."),
    ("path_cnn.fc.0.", "traj_L_1."),
    ("lidar_vae.encoder.0.", "lidar_model.encoder.MLP.L0."),
    ("lidar_vae.mu.", "lidar_model.encoder.linear_means."),
    ("lidar_vae.logvar.", "lidar_model.encoder.linear_log_var."),
    ("lidar_vae.decoder.0.", "lidar_model.decoder.MLP.L0."),
    ("lidar_vae.decoder.2.", "lidar_model.decoder.MLP.L1."),
    ("fusion.attention.", "mha."),
    ("fusion_fc.0.", "fc_L_1."),
    ("fusion_fc.3.", "fc_L_2."),
)
# The row-following checkpoint: the trunk and ``conv``; its head is not PAAD's.
ROW_FOLLOWING_NAMES: tuple[tuple[str, str], ...] = (
    *((f"{_TRUNK}{name}.", f"features.{i}.") for name, i in TRUNK_INDEX.items()),
    ("image_cnn.conv.", "conv."),
)
ROW_FOLLOWING_HEAD = ("fc.", "reg.")
REFERENCE_TENSORS = 152


def _rename(state: Mapping[str, torch.Tensor], table: tuple[tuple[str, str], ...],
            *, to_ours: bool) -> tuple[dict[str, torch.Tensor], list[str]]:
    """``state`` renamed by ``table`` (our names to theirs, or back), and the keys no prefix
    of the table names."""
    out: dict[str, torch.Tensor] = {}
    unknown: list[str] = []
    for key, value in state.items():
        for ours, theirs in table:
            src, dst = (theirs, ours) if to_ours else (ours, theirs)
            if key.startswith(src):
                out[dst + key[len(src):]] = value
                break
        else:
            unknown.append(key)
    return out, unknown


def reference_config() -> ModelConfig:
    """The model the authors' layouts describe: the paad architecture, trunk and conv frozen."""
    return ModelConfig(arch="paad", freeze_backbone=True)


def check_reference_shaped(config: ModelConfig) -> None:
    """Refuse a model the reference layout cannot hold (another arch, or an ablation)."""
    wrong = []
    if config.arch != "paad":
        wrong.append(f"architecture {config.arch}")
    if tuple(config.modalities) != ("camera", "lidar"):
        wrong.append(f"modalities {','.join(config.modalities)}")
    if config.fusion != "attention":
        wrong.append(f"fusion {config.fusion}")
    if config.path_view != "camera":
        wrong.append(f"path view {config.path_view}")
    if config.horizon != 10:
        wrong.append(f"horizon {config.horizon}")
    if wrong:
        raise TrainingError(f"the authors' layout holds the paad architecture with camera and "
                            f"LiDAR, attention and the camera-view path only; this model has "
                            f"{', '.join(wrong)}")


def to_reference(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Our paad-architecture state dict in the authors' trained-PAAD layout (152 tensors)."""
    out, unknown = _rename(state, REFERENCE_NAMES, to_ours=False)
    if unknown:
        raise TrainingError(f"{len(unknown)} tensor(s) have no place in the authors' layout, "
                            f"e.g. {', '.join(unknown[:4])}")
    return {k: v.detach().cpu().clone() for k, v in out.items()}


def detect_layout(state: Mapping[str, Any]) -> Layout | None:
    """Which of the authors' layouts a state dict is in (None: neither)."""
    if "image_model.features.1.weight" in state or "fc_L_2.weight" in state:
        return "reference"
    if "conv.weight" in state and "features.0.weight" in state:
        return "row-following"
    return None


def unwrap(data: Any) -> dict[str, torch.Tensor] | None:
    """The state dict inside what ``torch.load`` gave: itself, or ``data["state_dict"]``;
    a ``module.`` prefix on every key (DataParallel) is dropped. None: not a state dict."""
    if isinstance(data, Mapping) and "state_dict" in data:
        data = data["state_dict"]
    if not isinstance(data, Mapping) or not data or \
            not all(isinstance(v, torch.Tensor) for v in data.values()):
        return None
    state = {str(k): v for k, v in data.items()}
    if all(k.startswith("module.") for k in state):
        state = {k.removeprefix("module."): v for k, v in state.items()}
    return state


def load_author_state(model: PAAD, state: Mapping[str, torch.Tensor], layout: Layout,
                      source: str) -> None:
    """Load the authors' ``state`` into ``model`` (the paad architecture): every tensor of
    the layout, of the right shape, with nothing missing or left over; the row-following
    layout gives the trunk and ``conv`` only (its ``fc`` and ``reg`` head is not PAAD's)."""
    if model.config.arch != "paad" or model.image_cnn is None:
        raise TrainingError(f"{source}: the authors' {layout} layout loads into the paad "
                            f"architecture with the camera only, not {model.config.arch} with "
                            f"{','.join(model.config.modalities)}")
    own = model.state_dict()
    if layout == "reference":
        ours, unknown = _rename(state, REFERENCE_NAMES, to_ours=True)
        expected = set(own)
    else:
        body = {k: v for k, v in state.items() if not k.startswith(ROW_FOLLOWING_HEAD)}
        ours, unknown = _rename(body, ROW_FOLLOWING_NAMES, to_ours=True)
        expected = {k for k in own if k.startswith((_TRUNK, "image_cnn.conv."))}
    # Files saved by an old torch may lack BatchNorm's counters; they change nothing here.
    missing = sorted(k for k in expected - set(ours) if not k.endswith("num_batches_tracked"))
    unknown += sorted(set(ours) - expected)
    wrong = [k for k in ours if k in own and tuple(ours[k].shape) != tuple(own[k].shape)]
    if missing or unknown or wrong:
        parts = [f"{len(x)} {what} (e.g. {', '.join(x[:3])})" for x, what in
                 ((missing, "missing"), (unknown, "unexpected"), (wrong, "of another shape"))
                 if x]
        raise TrainingError(f"{source}: not the authors' {layout} layout: "
                            f"{'; '.join(parts)}")
    model.load_state_dict(ours, strict=False)  # checked above, key by key


def read_author_file(path: Path) -> tuple[dict[str, torch.Tensor], Layout] | None:
    """``(state dict, layout)`` of an authors' file, or None if ``path`` holds another kind
    of file (a paad-data checkpoint, say)."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # not a plain state dict (a paad-data checkpoint holds more)
        return None
    state = unwrap(data)
    if state is None:
        return None
    layout = detect_layout(state)
    return None if layout is None else (state, layout)


def save_reference(model: PAAD, path: Path) -> Path:
    """Write ``model`` in the authors' trained-PAAD layout, as their test script loads it
    (``model.load_state_dict(torch.load(path))``); atomically."""
    check_reference_shaped(model.config)
    state = to_reference(model.state_dict())
    return write_output(path, lambda tmp: torch.save(state, tmp), example="paad.pth")
