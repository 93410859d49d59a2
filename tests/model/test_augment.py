"""Colour jitter: factors in the documented ranges, greys stay grey, p = 0 is the identity."""

from __future__ import annotations

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data.model.augment import Jitter, colour_jitter, jitter_transforms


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
