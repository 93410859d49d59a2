"""ResNet-18 in plain torch, with torchvision's parameter names and shapes, so a torchvision
(or row-following pretrained) state dict loads as it is; and a tiny CNN for CPU runs.

Both map a (B, 3, 240, 320) image to a feature map: ResNet-18 to (B, 512, 8, 10), the tiny
CNN to (B, 32, 8, 10).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch
from torch import nn

from paad_data.errors import TrainingError


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with a shortcut (torchvision's ``BasicBlock``)."""

    def __init__(self, inplanes: int, planes: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample: nn.Module | None = None
        if stride != 1 or inplanes != planes:
            self.downsample = nn.Sequential(
                nn.Conv2d(inplanes, planes, 1, stride=stride, bias=False), nn.BatchNorm2d(planes)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        result: torch.Tensor = self.relu(out + identity)
        return result


class ResNet18(nn.Module):
    """The ResNet-18 trunk. With ``classifier`` (the variants), ``avgpool`` and ``fc`` exist
    only so that whole torchvision state dicts load strictly; the paad architecture's trunk
    has neither, as the reference's ``features.0`` (conv1 .. layer4) has not."""

    out_channels = 512

    def __init__(self, classifier: bool = True) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        self.layer1 = nn.Sequential(BasicBlock(64, 64), BasicBlock(64, 64))
        self.layer2 = nn.Sequential(BasicBlock(64, 128, 2), BasicBlock(128, 128))
        self.layer3 = nn.Sequential(BasicBlock(128, 256, 2), BasicBlock(256, 256))
        self.layer4 = nn.Sequential(BasicBlock(256, 512, 2), BasicBlock(512, 512))
        if classifier:
            self.avgpool = nn.AdaptiveAvgPool2d(1)
            self.fc = nn.Linear(512, 1000)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The feature map before the average pool: (B, 512, H/32, W/32)."""
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        out: torch.Tensor = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return out


class TinyCNN(nn.Module):
    """Three strided conv layers: a cheap stand-in for ResNet-18 on CPU and in tests."""

    out_channels = 32

    def __init__(self) -> None:
        super().__init__()
        self.features = nn.Sequential(
            nn.Conv2d(3, 8, 5, stride=4, padding=2), nn.BatchNorm2d(8), nn.ReLU(inplace=True),
            nn.Conv2d(8, 16, 3, stride=2, padding=1), nn.BatchNorm2d(16), nn.ReLU(inplace=True),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.BatchNorm2d(32), nn.ReLU(inplace=True),
            nn.MaxPool2d(2, ceil_mode=True),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x)  # type: ignore[no-any-return]


_PREFIXES = ("module.", "backbone.", "resnet.", "model.", "features.", "image_cnn.backbone.")
# The reference wraps the trunk as nn.Sequential(*resnet18.children()[:-2]): its children
# by position (2 and 3 are the ReLU and the max pool, without parameters).
TRUNK_INDEX = {"conv1": 0, "bn1": 1, "layer1": 4, "layer2": 5, "layer3": 6, "layer4": 7}
# Where the trunk sits in the authors' files: the row-following checkpoint, the trained PAAD.
AUTHOR_TRUNK_PREFIXES = ("features.", "image_model.features.0.")


def trunk_from_author_layout(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor] | None:
    """The trunk of an authors' state dict under torchvision's names, or None if ``state``
    holds no trunk in the authors' Sequential numbering."""
    by_index = {str(i): name for name, i in TRUNK_INDEX.items()}
    for prefix in AUTHOR_TRUNK_PREFIXES:
        if f"{prefix}4.0.conv1.weight" not in state:
            continue
        out: dict[str, torch.Tensor] = {}
        for key, value in state.items():
            if not key.startswith(prefix):
                continue
            index, _, rest = key[len(prefix):].partition(".")
            if index in by_index:
                out[f"{by_index[index]}.{rest}"] = value
        return out
    return None


def load_backbone_weights(backbone: ResNet18, path: Path) -> None:
    """Load a ResNet-18 trunk into ``backbone``: a torchvision state dict (an optional
    wrapper prefix and a classifier of any size are allowed) or the trunk of the authors'
    row-following checkpoint or trained PAAD; every trunk tensor must match."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise TrainingError(f"{path}: backbone weights file not found") from None
    except Exception as err:
        raise TrainingError(f"{path}: not a torch state dict: {err}") from err
    if isinstance(data, Mapping) and "state_dict" in data:
        data = data["state_dict"]
    if not isinstance(data, Mapping):
        raise TrainingError(f"{path}: holds a {type(data).__name__}, not a state dict")
    state = trunk_from_author_layout({str(k): v for k, v in data.items()})
    if state is None:
        state = {}
        for key, value in data.items():
            name = str(key)
            for prefix in _PREFIXES:
                name = name.removeprefix(prefix)
            state[name] = value
    own = {k: v for k, v in backbone.state_dict().items() if not k.startswith("fc.")}
    missing = [k for k in own if k not in state]
    wrong = [k for k in own if k in state and tuple(state[k].shape) != tuple(own[k].shape)]
    if missing or wrong:
        detail = ", ".join((missing + wrong)[:4])
        raise TrainingError(f"{path}: not a ResNet-18 state dict ({len(missing)} tensor(s) "
                            f"missing, {len(wrong)} of another shape, e.g. {detail})")
    backbone.load_state_dict({k: state[k] for k in own}, strict=False)
