"""The bird's-eye-view path image: robot at the bottom centre, mirror-symmetric in y."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from paad_data.render.bev import render_bev_path_image


def test_straight_path_runs_up_the_centre() -> None:
    xy = np.stack([np.arange(1, 10) * 0.2, np.zeros(9)], axis=1)
    img = render_bev_path_image(xy)
    assert img.shape == (128, 320) and img.dtype == np.uint8
    cols = np.flatnonzero(img.any(axis=0))
    assert cols.min() >= 154 and cols.max() <= 165
    rows = np.flatnonzero(img.any(axis=1))
    assert rows.min() < 20 and rows.max() > 100  # 0.2 m .. 1.8 m ahead


def test_nan_points_are_dropped_and_no_points_give_black() -> None:
    assert not render_bev_path_image(np.full((9, 2), np.nan)).any()
    xy = np.stack([np.arange(1, 10) * 0.2, np.zeros(9)], axis=1)
    xy[5:] = np.nan
    assert np.flatnonzero(render_bev_path_image(xy).any(axis=1)).min() > 50


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (9,), elements=st.floats(-1.5, 1.5)))
def test_mirrored_path_is_the_mirror_image_within_a_pixel(y: np.ndarray) -> None:
    xy = np.stack([np.arange(1, 10) * 0.2, y], axis=1)
    a = render_bev_path_image(xy)[:, ::-1]
    b = render_bev_path_image(xy * np.array([1.0, -1.0]))
    # np.flip mirrors about column 159.5, the renderer about 160, and cv2's thick lines
    # round asymmetrically: each image lies within a pixel (and a column) of the other.
    kernel = np.ones((3, 5), np.uint8)
    assert np.all(b[cv2.dilate(a, kernel) == 0] == 0)
    assert np.all(a[cv2.dilate(b, kernel) == 0] == 0)
    on_a, on_b = int(a.astype(bool).sum()), int(b.astype(bool).sum())
    assert abs(on_a - on_b) <= 0.1 * on_a + 20
