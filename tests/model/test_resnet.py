"""The ResNet-18 trunk has torchvision's parameter names and shapes, and loads its weights."""

from __future__ import annotations

import pytest
import torch

from paad_data.errors import TrainingError
from paad_data.model.resnet import ResNet18, load_backbone_weights


def _torchvision_resnet18() -> dict[str, tuple[int, ...]]:
    """torchvision.models.resnet18().state_dict(): names and shapes, written out by hand."""
    bn = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")

    def norm(prefix: str, c: int) -> dict[str, tuple[int, ...]]:
        return {f"{prefix}.{k}": (() if k == "num_batches_tracked" else (c,)) for k in bn}

    names: dict[str, tuple[int, ...]] = {"conv1.weight": (64, 3, 7, 7), **norm("bn1", 64)}
    inplanes = 64
    for layer, planes in ((1, 64), (2, 128), (3, 256), (4, 512)):
        for block in (0, 1):
            p = f"layer{layer}.{block}"
            cin = inplanes if block == 0 else planes
            names[f"{p}.conv1.weight"] = (planes, cin, 3, 3)
            names.update(norm(f"{p}.bn1", planes))
            names[f"{p}.conv2.weight"] = (planes, planes, 3, 3)
            names.update(norm(f"{p}.bn2", planes))
            if block == 0 and layer > 1:
                names[f"{p}.downsample.0.weight"] = (planes, cin, 1, 1)
                names.update(norm(f"{p}.downsample.1", planes))
        inplanes = planes
    names["fc.weight"] = (1000, 512)
    names["fc.bias"] = (1000,)
    return names


EXPECTED_COUNT = 122  # tensors in torchvision's resnet18 state dict


def test_names_and_shapes_match_torchvision() -> None:
    expected = _torchvision_resnet18()
    assert len(expected) == EXPECTED_COUNT
    ours = {k: tuple(v.shape) for k, v in ResNet18().state_dict().items()}
    assert list(ours) == list(expected)  # same names, same order
    assert ours == expected


def test_feature_map_is_32x_down() -> None:
    net = ResNet18().eval()
    with torch.no_grad():
        out = net(torch.zeros(1, 3, 240, 320))
    assert out.shape == (1, 512, 8, 10)


def test_weights_load_with_a_wrapper_prefix_and_another_classifier(tmp_path) -> None:
    source = ResNet18()
    for p in source.parameters():
        torch.nn.init.normal_(p)
    state = {f"module.{k}": v for k, v in source.state_dict().items() if not k.startswith("fc.")}
    state["module.fc.weight"] = torch.zeros(3, 512)  # a 3-way head of a navigation net
    path = tmp_path / "nav.pt"
    torch.save({"state_dict": state}, path)
    target = ResNet18()
    load_backbone_weights(target, path)
    assert torch.equal(target.layer3[1].conv2.weight, source.layer3[1].conv2.weight)
    assert torch.equal(target.bn1.running_var, source.bn1.running_var)


def test_foreign_weights_are_refused_with_the_file_name(tmp_path) -> None:
    path = tmp_path / "other.pt"
    torch.save({"conv1.weight": torch.zeros(8, 3, 3, 3)}, path)
    with pytest.raises(TrainingError, match=r"other\.pt.*not a ResNet-18"):
        load_backbone_weights(ResNet18(), path)
    with pytest.raises(TrainingError, match="not found"):
        load_backbone_weights(ResNet18(), tmp_path / "missing.pt")
