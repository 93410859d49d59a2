"""Choosing the device and the image backbone: ResNet-18 on a GPU, the tiny CNN on a CPU
unless asked otherwise (a ResNet-18 epoch on 2 CPU cores takes hours)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Literal

import torch

from paad_data.errors import TrainingError, UsageError
from paad_data.model.network import Backbone

DeviceChoice = Literal["auto", "cpu", "cuda"]


@dataclass(frozen=True)
class Placement:
    device: torch.device
    backbone: Backbone
    note: str | None  # what the CLI should tell the user about a choice made for them


def place(device: str, backbone: str | None) -> Placement:
    """Resolve ``--device`` and ``--backbone`` (None: the natural one for the device)."""
    if device not in ("auto", "cpu", "cuda"):
        raise UsageError(f"--device {device}: use auto, cpu or cuda")
    if backbone not in (None, "resnet18", "tiny"):
        raise UsageError(f"--backbone {backbone}: use resnet18 or tiny")
    cuda = torch.cuda.is_available()
    if device == "cuda" and not cuda:
        raise TrainingError("--device cuda: no CUDA GPU is visible to torch; use --device cpu")
    dev = torch.device("cuda" if device == "cuda" or (device == "auto" and cuda) else "cpu")
    note = None
    if backbone is None:
        if dev.type == "cuda":
            backbone = "resnet18"
        else:
            backbone = "tiny"
            note = ("no GPU in use: falling back to the tiny image backbone "
                    "(pass --backbone resnet18 to train ResNet-18 on the CPU anyway)")
    return Placement(dev, backbone, note)  # type: ignore[arg-type]


def default_workers(device: torch.device) -> int:
    """DataLoader workers: several on a GPU machine, one beside the training process on CPU."""
    cpus = os.cpu_count() or 1
    if device.type == "cuda":
        return max(1, min(8, cpus - 1))
    return 1 if cpus > 1 else 0
