"""The paad architecture against the authors' network (PAAD-MODEL.md), written here from
that description alone: the key names and shapes of both checkpoint layouts, with random
values, load with nothing missing or left over and export back to the same tensors; the
parameter counts; and the forward pass and the loss computed by the formulas, by hand."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F  # noqa: N812

from paad_data.errors import TrainingError
from paad_data.model.augment import Inputs
from paad_data.model.checkpoint import (
    export_checkpoint,
    init_weights,
    load_checkpoint,
    save_checkpoint,
)
from paad_data.model.loss import paad_loss, reference_alpha
from paad_data.model.network import PAAD, ModelConfig, Output
from paad_data.model.train_config import TrainConfig

Shapes = dict[str, tuple[int, ...]]


def _trunk(prefix: str) -> Shapes:
    """torchvision's ResNet-18 trunk (conv1 .. layer4) in the reference's Sequential
    numbering: 0 conv1, 1 bn1, 4..7 layer1..layer4, torchvision's block names inside."""
    def bn(p: str, c: int) -> Shapes:
        return {f"{p}.weight": (c,), f"{p}.bias": (c,), f"{p}.running_mean": (c,),
                f"{p}.running_var": (c,), f"{p}.num_batches_tracked": ()}

    out: Shapes = {f"{prefix}0.weight": (64, 3, 7, 7), **bn(f"{prefix}1", 64)}
    cin = 64
    for index, planes in ((4, 64), (5, 128), (6, 256), (7, 512)):
        for block in (0, 1):
            p = f"{prefix}{index}.{block}"
            inp = cin if block == 0 else planes
            out[f"{p}.conv1.weight"] = (planes, inp, 3, 3)
            out.update(bn(f"{p}.bn1", planes))
            out[f"{p}.conv2.weight"] = (planes, planes, 3, 3)
            out.update(bn(f"{p}.bn2", planes))
            if block == 0 and index > 4:
                out[f"{p}.downsample.0.weight"] = (planes, inp, 1, 1)
                out.update(bn(f"{p}.downsample.1", planes))
        cin = planes
    return out


def _linear(name: str, n_out: int, n_in: int) -> Shapes:
    return {f"{name}.weight": (n_out, n_in), f"{name}.bias": (n_out,)}


def _conv(name: str, n_out: int, n_in: int, k: int = 3) -> Shapes:
    return {f"{name}.weight": (n_out, n_in, k, k), f"{name}.bias": (n_out,)}


def reference_shapes() -> Shapes:
    """The authors' trained PAAD state dict (``nets/paad.pth``): 152 tensors."""
    return {
        **_trunk("image_model.features.0."), **_conv("image_model.features.1", 64, 512),
        **_conv("image_model.conv_L_1", 32, 64),
        **_conv("traj_model.conv_L_1", 8, 1), **_conv("traj_model.conv_L_2", 16, 8),
        **_conv("traj_model.conv_L_3", 32, 16),
        **_linear("lidar_model.encoder.MLP.L0", 128, 1081),
        **_linear("lidar_model.encoder.linear_means", 32, 128),
        **_linear("lidar_model.encoder.linear_log_var", 32, 128),
        **_linear("lidar_model.decoder.MLP.L0", 128, 32),
        **_linear("lidar_model.decoder.MLP.L1", 1081, 128),
        **_linear("img_L_1", 64, 640), **_linear("traj_L_1", 64, 640),
        "mha.in_proj_weight": (192, 64), "mha.in_proj_bias": (192,),
        **_linear("mha.out_proj", 64, 64),
        **_linear("fc_L_1", 128, 192), **_linear("fc_L_2", 10, 128),
    }


def row_following_shapes() -> Shapes:
    """The authors' row-following network's ``state_dict``: trunk, ``conv`` and its head."""
    return {**_trunk("features."), **_conv("conv", 64, 512), **_linear("fc", 64, 1280),
            **_linear("reg", 2, 64)}


def random_state(shapes: Shapes, seed: int) -> dict[str, torch.Tensor]:
    """Values that keep a deep net's activations of order one: weights scaled by their
    fan-in, BatchNorm near identity with positive variances."""
    g = torch.Generator().manual_seed(seed)
    out: dict[str, torch.Tensor] = {}
    for key, shape in shapes.items():
        if key.endswith("num_batches_tracked"):
            out[key] = torch.randint(0, 1000, (), generator=g)
        elif key.endswith("running_var"):
            out[key] = 0.5 + torch.rand(shape, generator=g)
        elif key.endswith("running_mean"):
            out[key] = 0.1 * torch.randn(shape, generator=g)
        elif len(shape) >= 2:
            fan_in = math.prod(shape[1:]) if key != "mha.in_proj_weight" else shape[1]
            out[key] = torch.randn(shape, generator=g) * math.sqrt(2.0 / fan_in)
        elif ".bn" in key or ".downsample.1." in key or key.startswith(("features.1.",
                                                                         "image_model.features.0.1.")):
            out[key] = (0.5 + torch.rand(shape, generator=g)) if key.endswith("weight") \
                else 0.1 * torch.randn(shape, generator=g)
        else:
            out[key] = 0.05 * torch.randn(shape, generator=g)
    return out


@pytest.fixture(scope="module")
def reference_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    state = random_state(reference_shapes(), seed=1)
    path = tmp_path_factory.mktemp("authors") / "paad.pth"
    torch.save(state, path)
    return path, state


def test_the_layouts_described_have_152_tensors_and_the_counts_add_up() -> None:
    shapes = reference_shapes()
    assert len(shapes) == 152
    params = {k: v for k, v in shapes.items() if not k.split(".")[-1].startswith(
        ("running_", "num_batches"))}
    assert sum(math.prod(s) for s in params.values()) == 11_910_947
    frozen = sum(math.prod(s) for k, s in params.items() if k.startswith("image_model.features."))
    assert 11_910_947 - frozen == 439_459


def test_parameter_counts_equal_the_reference() -> None:
    model = PAAD(ModelConfig(arch="paad", freeze_backbone=True))
    assert sum(p.numel() for p in model.parameters()) == 11_910_947
    assert sum(p.numel() for p in model.parameters() if p.requires_grad) == 439_459
    assert len(model.state_dict()) == 152


def test_the_authors_trained_paad_loads_with_every_tensor(reference_file) -> None:
    path, state = reference_file
    model, config = load_checkpoint(path, arch="paad")
    assert config.model.arch == "paad" and config.model.freeze_backbone
    ours = model.state_dict()
    assert len(ours) == len(state) == 152
    # Every reference tensor landed somewhere, once, unchanged.
    taken = set()
    for key, value in state.items():
        hits = [k for k, v in ours.items() if k not in taken and v.shape == value.shape
                and torch.equal(v, value)]
        assert hits, key
        taken.add(hits[0])
    assert torch.equal(ours["image_cnn.conv.weight"], state["image_model.features.1.weight"])
    assert torch.equal(ours["image_cnn.backbone.layer4.1.bn2.running_var"],
                       state["image_model.features.0.7.1.bn2.running_var"])
    assert torch.equal(ours["lidar_vae.logvar.weight"],
                       state["lidar_model.encoder.linear_log_var.weight"])
    with pytest.raises(TrainingError, match="not tiny"):
        load_checkpoint(path, arch="tiny")


def test_both_layouts_start_a_model_and_foreign_keys_are_named(reference_file,
                                                              tmp_path) -> None:
    path, state = reference_file
    model = PAAD(ModelConfig(freeze_backbone=True))
    assert init_weights(model, path) == "reference"
    assert torch.equal(model.state_dict()["fusion_fc.3.weight"], state["fc_L_2.weight"])

    row = random_state(row_following_shapes(), seed=2)
    row_path = tmp_path / "row_following.pth.tar"
    torch.save({"state_dict": row, "epoch": 30}, row_path)
    fresh = PAAD(ModelConfig(freeze_backbone=True))
    before = {k: v.clone() for k, v in fresh.state_dict().items()}
    assert init_weights(fresh, row_path) == "row-following"
    after = fresh.state_dict()
    assert torch.equal(after["image_cnn.backbone.conv1.weight"], row["features.0.weight"])
    assert torch.equal(after["image_cnn.backbone.layer2.0.downsample.1.running_mean"],
                       row["features.5.0.downsample.1.running_mean"])
    assert torch.equal(after["image_cnn.conv.bias"], row["conv.bias"])
    loaded = [k for k in after if not torch.equal(after[k], before[k])
              or k.startswith(("image_cnn.backbone.", "image_cnn.conv."))]
    assert all(k.startswith(("image_cnn.backbone.", "image_cnn.conv.")) for k in loaded)
    assert len([k for k in after if k.startswith(("image_cnn.backbone.", "image_cnn.conv."))]) \
        == len(row) - 4  # all of it but the heading head (fc, reg)

    broken = dict(row)
    del broken["features.6.1.conv2.weight"]
    broken["features.9.weight"] = torch.zeros(3)
    bad = tmp_path / "broken.pth"
    torch.save({"state_dict": broken}, bad)
    with pytest.raises(TrainingError, match=r"1 missing .*features\.0\.6|1 missing"):
        init_weights(PAAD(ModelConfig()), bad)
    with pytest.raises(TrainingError, match="into the paad architecture"):
        init_weights(PAAD(ModelConfig(arch="tiny")), row_path)


def test_export_round_trips_to_the_same_tensors(reference_file, tmp_path) -> None:
    path, state = reference_file
    model, config = load_checkpoint(path)
    ours = save_checkpoint(tmp_path / "best.pt", model, dataclasses.replace(
        config, dataset=tmp_path, split=tmp_path), epoch=1, metrics={})
    out = export_checkpoint(ours, tmp_path / "paad.pth")
    back = torch.load(out, weights_only=True)
    assert list(back) == list(state) or set(back) == set(state)
    assert all(torch.equal(back[k], state[k]) and back[k].dtype == state[k].dtype
               for k in state)
    # The authors' test script: model.load_state_dict(torch.load(path)) strictly.
    again, _ = load_checkpoint(out)
    assert all(torch.equal(a, b) for a, b in zip(again.state_dict().values(),
                                                 model.state_dict().values(), strict=True))
    tiny = PAAD(ModelConfig(arch="tiny"))
    tiny_ckpt = save_checkpoint(tmp_path / "tiny.pt", tiny, TrainConfig(
        dataset=tmp_path, split=tmp_path, model=tiny.config), epoch=1, metrics={})
    with pytest.raises(TrainingError, match="architecture tiny"):
        export_checkpoint(tiny_ckpt, tmp_path / "tiny.pth")


def test_export_checkpoint_command(cli, reference_file, tmp_path, monkeypatch, capsys) -> None:
    path, state = reference_file
    model, config = load_checkpoint(path)
    ours = save_checkpoint(tmp_path / "best.pt", model, dataclasses.replace(
        config, dataset=tmp_path, split=tmp_path), epoch=1, metrics={})
    out = tmp_path / "exported.pth"
    code, stdout, err = cli("export-checkpoint", str(ours), "--layout",
                             "reference", "-o", str(out))
    assert code == 0, err
    assert "152 tensors" in stdout
    back = torch.load(out, weights_only=True)
    assert set(back) == set(state) and all(torch.equal(back[k], state[k]) for k in state)


# The reference network by its formulas (PAAD-MODEL.md), on the reference's key names.

def _bn(x: torch.Tensor, s: dict, p: str) -> torch.Tensor:
    return (x - s[f"{p}.running_mean"][None, :, None, None]) / torch.sqrt(
        s[f"{p}.running_var"][None, :, None, None] + 1e-5) * s[f"{p}.weight"][None, :, None, None] \
        + s[f"{p}.bias"][None, :, None, None]


def _trunk_forward(x: torch.Tensor, s: dict, p: str) -> torch.Tensor:
    x = torch.relu(_bn(F.conv2d(x, s[f"{p}0.weight"], stride=2, padding=3), s, f"{p}1"))
    x = F.max_pool2d(x, 3, stride=2, padding=1)
    for index in (4, 5, 6, 7):
        for block in (0, 1):
            b = f"{p}{index}.{block}"
            stride = 2 if block == 0 and index > 4 else 1
            y = torch.relu(_bn(F.conv2d(x, s[f"{b}.conv1.weight"], stride=stride, padding=1),
                               s, f"{b}.bn1"))
            y = _bn(F.conv2d(y, s[f"{b}.conv2.weight"], padding=1), s, f"{b}.bn2")
            short = x
            if f"{b}.downsample.0.weight" in s:
                short = _bn(F.conv2d(x, s[f"{b}.downsample.0.weight"], stride=stride), s,
                            f"{b}.downsample.1")
            x = torch.relu(y + short)
    return x


def _lin(x: torch.Tensor, s: dict, name: str) -> torch.Tensor:
    return x @ s[f"{name}.weight"].T + s[f"{name}.bias"]


def reference_forward(s: dict, image: torch.Tensor, path: torch.Tensor, lidar: torch.Tensor
                      ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Probabilities (B, 10), mu and log-variance, by PAAD-MODEL.md's layers, in eval mode."""
    batch = image.shape[0]
    x = _trunk_forward(image, s, "image_model.features.0.")
    assert x.shape == (batch, 512, 8, 10)
    x = F.conv2d(x, s["image_model.features.1.weight"], s["image_model.features.1.bias"],
                 stride=2, padding=1)  # no activation
    assert x.shape == (batch, 64, 4, 5)
    x = torch.relu(F.conv2d(x, s["image_model.conv_L_1.weight"], s["image_model.conv_L_1.bias"],
                            padding=1))
    img = torch.relu(_lin(x.reshape(batch, 640), s, "img_L_1"))

    t = torch.relu(F.conv2d(path, s["traj_model.conv_L_1.weight"], s["traj_model.conv_L_1.bias"],
                            stride=2, padding=1))
    t = F.max_pool2d(t, (1, 2))
    t = torch.relu(F.conv2d(t, s["traj_model.conv_L_2.weight"], s["traj_model.conv_L_2.bias"],
                            stride=2, padding=1))
    t = F.max_pool2d(t, 2)
    t = torch.relu(F.conv2d(t, s["traj_model.conv_L_3.weight"], s["traj_model.conv_L_3.bias"],
                            stride=2, padding=1))
    t = F.max_pool2d(t, 2)
    assert t.shape == (batch, 32, 4, 5)
    traj = torch.relu(_lin(t.reshape(batch, 640), s, "traj_L_1"))

    h = torch.relu(_lin(lidar, s, "lidar_model.encoder.MLP.L0"))
    mu = _lin(h, s, "lidar_model.encoder.linear_means")
    logvar = _lin(h, s, "lidar_model.encoder.linear_log_var")
    lid = torch.cat([mu, logvar], dim=1)

    # Two tokens of 64, 8 heads of 8, softmax(q k^T / sqrt(8)) v, output projection, residual.
    tokens = torch.stack([img, lid], dim=1)  # (B, 2, 64)
    w, bias = s["mha.in_proj_weight"], s["mha.in_proj_bias"]
    q, k, v = (tokens @ w[i * 64:(i + 1) * 64].T + bias[i * 64:(i + 1) * 64] for i in range(3))

    def heads(a: torch.Tensor) -> torch.Tensor:
        return a.reshape(batch, 2, 8, 8).transpose(1, 2)  # (B, heads, tokens, 8)

    weights = torch.softmax(heads(q) @ heads(k).transpose(-1, -2) / math.sqrt(8), dim=-1)
    mixed = (weights @ heads(v)).transpose(1, 2).reshape(batch, 2, 64)
    fused = tokens + _lin(mixed, s, "mha.out_proj")
    feature = torch.cat([fused.reshape(batch, 128), traj], dim=1)  # 192
    hidden = torch.relu(_lin(feature, s, "fc_L_1"))  # dropout: identity in eval
    return torch.sigmoid(_lin(hidden, s, "fc_L_2")), mu, logvar


def _inputs(batch: int, seed: int) -> Inputs:
    g = torch.Generator().manual_seed(seed)
    return Inputs(image=torch.randn(batch, 3, 240, 320, generator=g),
                  path=(torch.rand(batch, 1, 128, 320, generator=g) < 0.1).float(),
                  lidar=torch.rand(batch, 1081, generator=g))


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_forward_pass_equals_the_formulas(reference_file, dtype: torch.dtype) -> None:
    """The model and the formulas in the same precision: float64 (they agree to rounding,
    1e-13 measured) and float32, as the model runs (5.9e-6 apart at most on one CPU,
    1.9e-5 on another: the order in which its kernels sum depends on the CPU)."""
    path, state = reference_file
    model, _ = load_checkpoint(path)
    inputs = _inputs(3, seed=5)
    same = {k: v.to(dtype) if v.is_floating_point() else v for k, v in state.items()}
    with torch.no_grad():
        expected, mu, logvar = reference_forward(same, inputs.image.to(dtype),
                                                 inputs.path.to(dtype), inputs.lidar.to(dtype))
        expected, mu, logvar = expected.double(), mu.double(), logvar.double()
        out = model.to(dtype)(Inputs(inputs.image.to(dtype), inputs.path.to(dtype),
                                     inputs.lidar.to(dtype)))
    probs = torch.sigmoid(out.logits).double()
    assert expected.std() > 0.01  # the scores differ between inputs and steps
    tolerance = 1e-10 if dtype == torch.float64 else 1e-4
    assert torch.allclose(probs, expected, atol=tolerance, rtol=0)
    assert out.mu is not None and out.logvar is not None
    assert torch.allclose(out.mu.double(), mu, atol=1e-5)
    assert torch.allclose(out.logvar.double(), logvar, atol=1e-5)


def test_loss_equals_the_reference_formula(reference_file) -> None:
    """(SSE + KL + alpha x sum over steps and rows of BCE) / B, the decoder on a sampled z."""
    path, state = reference_file
    model, _ = load_checkpoint(path)
    model.train()
    inputs = _inputs(4, seed=6)
    labels = (torch.rand(4, 10, generator=torch.Generator().manual_seed(7)) < 0.3).float()
    torch.manual_seed(11)
    out = model(inputs)
    # The reparameterisation draws the first random numbers of the forward pass.
    torch.manual_seed(11)
    eps = torch.randn(4, 32)
    z = out.mu + eps * torch.exp(0.5 * out.logvar)
    recon = torch.sigmoid(_lin(torch.relu(_lin(z, state, "lidar_model.decoder.MLP.L0")), state,
                               "lidar_model.decoder.MLP.L1"))
    assert out.recon is not None
    assert torch.allclose(out.recon, recon, atol=1e-5)

    alpha = reference_alpha(9_923, 16)
    assert alpha == pytest.approx(6.21)
    p = torch.sigmoid(out.logits)
    bce = -(labels * torch.log(p) + (1 - labels) * torch.log(1 - p)).sum()
    sse = ((recon - inputs.lidar) ** 2).sum()
    kl = -0.5 * (1 + out.logvar - out.mu ** 2 - out.logvar.exp()).sum()
    expected = (sse + kl + alpha * bce) / 4
    parts = paad_loss(out, labels, torch.ones(4), inputs.lidar, alpha)
    assert float(parts.total.detach()) == pytest.approx(float(expected.detach()), rel=1e-5)
    # The same loss with the BCE averaged over the steps needs alpha' = 10 x alpha.
    mean = paad_loss(out, labels, torch.ones(4), inputs.lidar, 10 * alpha, bce_reduction="mean")
    assert float(mean.total.detach()) == pytest.approx(float(expected.detach()), rel=1e-5)


def test_frozen_parts_of_the_reference_do_not_train(reference_file) -> None:
    path, _ = reference_file
    model, _ = load_checkpoint(path)
    model.train()
    out: Output = model(_inputs(2, seed=8))
    out.logits.sum().backward()
    assert model.image_cnn is not None
    assert all(p.grad is None for p in model.image_cnn.backbone.parameters())
    assert model.image_cnn.conv.weight.grad is None
    assert model.image_cnn.reduce[0].weight.grad is not None


def test_evaluate_and_replay_take_the_authors_file(cli, reference_file, tiny_dataset, tmp_path,
                                                   monkeypatch, capsys) -> None:
    """``paad-data evaluate paad.pth --arch paad`` scores with the authors' trained file
    directly, and replay's model loader takes it too."""
    import json

    import numpy as np

    from paad_data.model.evaluate import read_predictions
    from paad_data.model.metrics import average_precision
    from paad_data.replay.run import model_predictor
    from paad_data.store.splits import read_split

    path, _ = reference_file
    split = tiny_dataset.splits / "test.parquet"
    code, stdout, err = cli("evaluate", str(path), "--arch", "paad",
                             "--split", str(split), "--dataset", str(tiny_dataset.root),
                             "--device", "cpu", "--json", "-o", str(tmp_path / "eval"))
    assert code == 0, err
    report = json.loads(stdout)
    rows = read_split(tiny_dataset.root, split)
    assert report["overall"]["datapoints"] == len(rows)
    labels, scores = read_predictions(tmp_path / "eval" / "predictions.parquet")
    assert report["overall"]["pr_auc"] == pytest.approx(average_precision(labels, scores))
    assert scores.dtype == np.float32 and scores.shape == (len(rows), 10)

    _, horizon, config = model_predictor(path)
    assert horizon == 10 and config.model.arch == "paad"

    code, _, err = cli("evaluate", str(path), "--split",
                        str(tmp_path / "elsewhere.parquet"))
    assert code != 0 and "records no dataset" in err


def test_training_starts_from_init_from_and_optimises_the_unfrozen_part(reference_file,
                                                                        tmp_path) -> None:
    from paad_data.model.train import _build

    path, state = reference_file
    config = TrainConfig(dataset=tmp_path, split=tmp_path, init_from=path)  # the paper's
    model, optimizer = _build(config, torch.device("cpu"))
    assert torch.equal(model.state_dict()["fusion_fc.3.weight"], state["fc_L_2.weight"])
    assert torch.equal(model.state_dict()["image_cnn.backbone.conv1.weight"],
                       state["image_model.features.0.0.weight"])
    optimised = sum(p.numel() for group in optimizer.param_groups for p in group["params"])
    assert optimised == 439_459
    group = optimizer.param_groups[0]
    assert (group["lr"], group["weight_decay"]) == (5e-4, 1.5e-4)
