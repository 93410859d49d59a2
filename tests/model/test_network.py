"""PAAD's shapes, each ablation training for one step, the frozen part and its BatchNorm,
and ResNet-18 on a CPU."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from paad_data import names
from paad_data.errors import TrainingError, UsageError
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
    ModelConfig(freeze_backbone=True),
    ModelConfig(arch="tiny"),
    ModelConfig(arch="tiny", modalities=("camera",)),
    ModelConfig(modalities=("lidar",)),
    ModelConfig(arch="tiny", fusion="mlp"),
    ModelConfig(arch="tiny", recon=False),
    ModelConfig(arch="tiny", path_view="bev"),
], ids=["paad-frozen", "tiny", "camera", "lidar", "mlp", "no-recon", "bev"])
def test_each_ablation_trains_one_step(config: ModelConfig) -> None:
    model, recon = _one_step(config)
    assert (model.image_cnn is None) == ("camera" not in config.modalities)
    assert (model.lidar_vae is None) == ("lidar" not in config.modalities)
    assert (recon > 0) == (config.recon and "lidar" in config.modalities)
    width = model.fusion_fc[0].in_features
    assert width == 64 * (1 + len(config.modalities))


@pytest.mark.parametrize("arch", ["paad", "tiny"])
@pytest.mark.parametrize("bn_frozen", [False, True])
def test_frozen_part_gets_no_gradient_and_its_batchnorm_as_asked(arch: str,
                                                                  bn_frozen: bool) -> None:
    """The reference switches requires_grad off only: the frozen trunk stays in train mode
    and its BatchNorm running statistics keep updating; ``bn_frozen`` keeps them fixed."""
    config = ModelConfig(arch=arch, freeze_backbone=True, bn_frozen=bn_frozen)  # type: ignore[arg-type]
    model, _ = _one_step(config)
    assert model.image_cnn is not None
    fixed = model.fixed()
    assert fixed == ([model.image_cnn.backbone, model.image_cnn.conv] if arch == "paad"
                     else [model.image_cnn.backbone])
    for part in fixed:
        assert not any(p.requires_grad for p in part.parameters())
        assert part.training != bn_frozen
    torch.manual_seed(0)
    start = PAAD(config)  # the weights _one_step started from
    trunk = model.image_cnn.backbone
    assert all(torch.equal(a, b) for a, b in zip(trunk.parameters(),
                                                 start.image_cnn.backbone.parameters(),
                                                 strict=True))
    stats = [(n, b) for n, b in trunk.named_buffers() if n.endswith("running_mean")]
    before = dict(start.image_cnn.backbone.named_buffers())
    moved = not all(torch.equal(b, before[n]) for n, b in stats)
    assert stats and moved != bn_frozen
    trained = [n for n, p in model.named_parameters() if p.requires_grad]
    assert trained and all(not n.startswith("image_cnn.backbone.") for n in trained)


def test_resnet18_forward_and_backward_on_cpu() -> None:
    model = PAAD(ModelConfig(arch="resnet18-1x1")).train()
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


def test_bad_modalities_and_archs_are_usage_errors_without_flag_names() -> None:
    with pytest.raises(UsageError, match="modalities radar: give camera") as err:
        ModelConfig(modalities=("radar",))
    assert "--" not in str(err.value)  # the library says what is wrong; the CLI names flags
    with pytest.raises(UsageError, match="architecture 'resnet50'"):
        ModelConfig(arch="resnet50")  # type: ignore[arg-type]


@pytest.mark.parametrize(("key", "shape"), [
    (names.ARR_IMAGE, (2, 100, 100, 3)),
    (names.ARR_LIDAR, (2, 1000)),
    (names.ARR_PATH_IMAGE, (2, 240, 320)),
    (names.ARR_IMAGE, (240, 320, 3)),  # one sample without its batch axis
])
def test_predict_refuses_inputs_of_another_shape(key: str, shape: tuple[int, ...]) -> None:
    model = PAAD(ModelConfig(arch="tiny"))
    batch = {names.ARR_PATH_IMAGE: np.zeros((2, 128, 320), np.uint8),
             names.ARR_IMAGE: np.zeros((2, 240, 320, 3), np.uint8),
             names.ARR_LIDAR: np.ones((2, 1081), np.float32)}
    assert predict(model, batch).shape == (2, 10)
    batch[key] = np.zeros(shape, batch[key].dtype)
    with pytest.raises(TrainingError, match=rf"predict: '{key}' has shape \(") as err:
        predict(model, batch)
    assert "\n" not in str(err.value)


def test_predict_refuses_inputs_of_different_batch_sizes() -> None:
    model = PAAD(ModelConfig(arch="tiny"))
    batch = {names.ARR_PATH_IMAGE: np.zeros((2, 128, 320), np.uint8),
             names.ARR_IMAGE: np.zeros((3, 240, 320, 3), np.uint8),
             names.ARR_LIDAR: np.ones((2, 1081), np.float32)}
    with pytest.raises(TrainingError, match="different numbers of samples"):
        predict(model, batch)
