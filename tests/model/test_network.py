"""PAAD's shapes, each ablation training for one step, and ResNet-18 on a CPU."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from paad_data import names
from paad_data.errors import UsageError
from paad_data.model.augment import prepare
from paad_data.model.checkpoint import predict
from paad_data.model.loss import paad_loss
from paad_data.model.network import PAAD, ModelConfig, PathCNN


def _batch(n: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        names.ARR_IMAGE: torch.randint(0, 256, (n, 240, 320, 3), dtype=torch.uint8, generator=g),
        names.ARR_PATH_IMAGE: torch.randint(0, 2, (n, 128, 320), dtype=torch.uint8,
                                            generator=g) * 255,
        names.ARR_LIDAR: torch.rand(n, names.N_LIDAR_BEAMS, generator=g) * 3,
        names.ARR_LABEL: torch.randint(0, 2, (n, 10), generator=g).to(torch.uint8),
        names.COL_WEIGHT: torch.ones(n),
    }


def _one_step(config: ModelConfig, n: int = 4) -> tuple[PAAD, float]:
    torch.manual_seed(0)
    model = PAAD(config).train()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    batch = _batch(n)
    inputs = prepare(batch, torch.device("cpu"))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    out = model(inputs)
    assert out.logits.shape == (n, 10)
    parts = paad_loss(out, batch[names.ARR_LABEL], batch[names.COL_WEIGHT], inputs.lidar, 100.0)
    opt.zero_grad()
    parts.total.backward()
    opt.step()
    changed = [k for k, v in model.state_dict().items() if not torch.equal(v, before[k])]
    assert any(k.startswith("fusion_fc.") for k in changed)
    assert any(k.startswith("path_cnn.") for k in changed)
    return model, float(parts.recon.detach())


def test_path_cnn_flattens_to_640() -> None:
    conv = PathCNN().conv
    assert conv(torch.zeros(1, 1, 128, 320)).shape == (1, 32, 4, 5)


@pytest.mark.parametrize("config", [
    ModelConfig(),
    ModelConfig(modalities=("camera",)),
    ModelConfig(modalities=("lidar",)),
    ModelConfig(fusion="mlp"),
    ModelConfig(recon=False),
    ModelConfig(path_view="bev"),
], ids=["paad", "camera", "lidar", "mlp", "no-recon", "bev"])
def test_each_ablation_trains_one_step(config: ModelConfig) -> None:
    model, recon = _one_step(config)
    assert (model.image_cnn is None) == ("camera" not in config.modalities)
    assert (model.lidar_vae is None) == ("lidar" not in config.modalities)
    assert (recon > 0) == (config.recon and "lidar" in config.modalities)
    width = model.fusion_fc[0].in_features
    assert width == 64 * (1 + len(config.modalities))


def test_frozen_backbone_does_not_move() -> None:
    model, _ = _one_step(ModelConfig(freeze_backbone=True))
    assert model.image_cnn is not None
    assert not any(p.requires_grad for p in model.image_cnn.backbone.parameters())
    assert not model.image_cnn.backbone.training


def test_resnet18_forward_and_backward_on_cpu() -> None:
    model = PAAD(ModelConfig(backbone="resnet18")).train()
    batch = _batch(2)
    inputs = prepare(batch, torch.device("cpu"))
    out = model(inputs)
    parts = paad_loss(out, batch[names.ARR_LABEL], batch[names.COL_WEIGHT], inputs.lidar, 100.0)
    parts.total.backward()
    assert model.image_cnn is not None
    grad = model.image_cnn.backbone.conv1.weight.grad
    assert grad is not None and float(grad.abs().sum()) > 0


def test_predict_gives_probabilities_and_ignores_dropout() -> None:
    model = PAAD(ModelConfig(modalities=("lidar",), path_view="bev")).train()
    raw = _batch(3)
    xy = np.stack([np.stack([np.arange(1, 10) * 0.2, np.zeros(9)], 1)] * 3).astype(np.float32)
    batch = {names.ARR_PATH_XY: xy, names.ARR_LIDAR: raw[names.ARR_LIDAR].numpy()}
    p = predict(model, batch)
    assert p.shape == (3, 10) and np.all((p > 0) & (p < 1))
    assert np.array_equal(p, predict(model, batch))
    assert model.training  # predict leaves the mode as it found it


def test_bad_modalities_are_a_usage_error() -> None:
    with pytest.raises(UsageError, match="--modalities"):
        ModelConfig(modalities=("radar",))
