"""Colour jitter: factors in the documented ranges, greys stay grey, p = 0 is the identity."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data import names
from paad_data.model.augment import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    Jitter,
    _path_planes,
    colour_jitter,
    frame_normaliser,
    jitter_transforms,
    prepare,
    to_planes,
)


def test_no_jitter_at_p_zero() -> None:
    image = torch.rand(4, 3, 24, 32) * 255
    out = colour_jitter(image, Jitter(p=0.0), torch.Generator().manual_seed(0))
    assert torch.allclose(out, image)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.floats(10, 240))
def test_grey_images_stay_grey(seed: int, level: float) -> None:
    image = torch.full((3, 3, 8, 8), level)
    out = colour_jitter(image, Jitter(p=1.0), torch.Generator().manual_seed(seed))
    assert torch.allclose(out[:, 0], out[:, 1], atol=1e-3)
    assert torch.allclose(out[:, 1], out[:, 2], atol=1e-3)
    assert float(out.min()) >= 0 and float(out.max()) <= 255


def test_factors_follow_torchvision_ranges_and_p() -> None:
    gen = torch.Generator().manual_seed(1)
    matrix, gain, mean_weight = jitter_transforms(4000, Jitter(), torch.device("cpu"), gen)
    applied = ~torch.isclose(gain, torch.ones_like(gain)) | (mean_weight != 0)
    assert 0.45 < float(applied.float().mean()) < 0.55
    assert float(gain.min()) >= 0.5 * 0.75 - 1e-6 and float(gain.max()) <= 1.5 * 1.25 + 1e-6
    # Every matrix keeps greys grey: its rows sum to one.
    assert torch.allclose(matrix.sum(dim=2), torch.ones(4000, 3), atol=1e-5)


def test_jitter_changes_colours_and_is_seeded() -> None:
    image = torch.rand(8, 3, 16, 16) * 255
    a = colour_jitter(image, Jitter(p=1.0), torch.Generator().manual_seed(5))
    b = colour_jitter(image, Jitter(p=1.0), torch.Generator().manual_seed(5))
    assert torch.equal(a, b)
    assert float((a - image).abs().mean()) > 1.0


def _torch_normalised(raw: torch.Tensor) -> torch.Tensor:
    """The normalisation written plainly: NCHW float, (x / 255 - mean) / std as prepare had it."""
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    image = raw.permute(0, 3, 1, 2).contiguous().float()
    return image.mul_(1.0 / (255.0 * std)).sub_(mean / std)


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 5), st.integers(1, 40), st.integers(1, 40), st.integers(0, 2**31))
def test_planes_match_torch_within_float32_rounding(b: int, h: int, w: int, seed: int) -> None:
    gen = torch.Generator().manual_seed(seed)
    raw = torch.randint(0, 256, (b, h, w, 3), dtype=torch.uint8, generator=gen)
    raw[0, 0, 0] = torch.tensor([0, 255, 128], dtype=torch.uint8)
    batch = {names.ARR_IMAGE: raw, names.ARR_PATH_IMAGE: raw[..., 0].clone()}
    got = prepare(batch, torch.device("cpu"))
    want = _torch_normalised(raw)
    assert got.image.shape == (b, 3, h, w) and got.image.dtype == torch.float32
    assert torch.allclose(got.image, want, rtol=0, atol=4 * torch.finfo(torch.float32).eps)
    assert torch.equal(to_planes(raw), raw.permute(0, 3, 1, 2).float())  # exact without scale
    assert torch.equal(got.path, raw[..., 0].unsqueeze(1).float().mul_(1.0 / 255.0))


def test_jittered_batches_are_normalised_after_the_jitter() -> None:
    raw = torch.randint(0, 256, (6, 12, 16, 3), dtype=torch.uint8,
                        generator=torch.Generator().manual_seed(0))
    batch = {names.ARR_IMAGE: raw, names.ARR_PATH_IMAGE: raw[..., 0].clone()}
    got = prepare(batch, torch.device("cpu"), Jitter(p=1.0), torch.Generator().manual_seed(5))
    jittered = colour_jitter(raw.permute(0, 3, 1, 2).float(), Jitter(p=1.0),
                             torch.Generator().manual_seed(5))
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    assert torch.allclose(got.image, (jittered / 255.0 - mean) / std, atol=1e-5)


def test_a_frame_normalised_alone_is_the_batchs_normalisation_bit_for_bit() -> None:
    """``frame_normaliser`` (the loader threads' per-frame path) gives exactly the floats
    that ``prepare`` gives for the batch on a CPU, every uint8 value in every channel."""
    gen = torch.Generator().manual_seed(4)
    raw = torch.randint(0, 256, (3, 240, 320, 3), dtype=torch.uint8, generator=gen)
    raw[0].view(-1, 3)[:256] = torch.arange(256, dtype=torch.uint8).view(256, 1)
    batch = {names.ARR_IMAGE: raw, names.ARR_PATH_IMAGE: raw[..., 0].clone()}
    want = prepare(batch, torch.device("cpu")).image
    normalise = frame_normaliser()
    out = np.full((3, 3, 240, 320), np.nan, np.float32)
    for i in range(3):
        normalise(raw[i].numpy(), out[i])
    assert torch.equal(torch.from_numpy(out), want)


def test_path_planes_are_torchs_product_for_every_value() -> None:
    values = torch.arange(256, dtype=torch.uint8).view(2, 8, 16)
    want = values.unsqueeze(1) * (1.0 / 255.0)  # torch's own kernel, as before
    got = _path_planes(values)
    assert got.dtype == torch.float32 and got.shape == (2, 1, 8, 16)
    assert torch.equal(got, want)
    strided = values.transpose(1, 2)  # not contiguous: the same values
    assert torch.equal(_path_planes(strided), strided.unsqueeze(1) * (1.0 / 255.0))
    floats = values.float()
    assert torch.equal(_path_planes(floats), floats.unsqueeze(1) * (1.0 / 255.0))
