"""The path projection against hand-computed pixels (REFERENCE.md formula)."""

from __future__ import annotations

import numpy as np

from paad_data.config import CameraConfig
from paad_data.render import project_path, render_path_image


def test_projection_hand_computed() -> None:
    # x = 1.0 m ahead, y = 0.1 m left: u = 160 - 460 * 0.1 / 1.0 = 114, v = 120 + 460 * 0.23 = 225.8
    uv = project_path(np.array([[1.0, 0.1], [2.0, -0.2]]))
    np.testing.assert_allclose(uv, [[114.0, 225.8], [206.0, 172.9]])


def test_points_behind_camera_are_dropped_not_mirrored() -> None:
    uv = project_path(np.array([[-1.0, 0.1], [0.05, 0.0], [0.0, 0.0], [np.nan, 0.0], [1.0, 0.0]]))
    np.testing.assert_allclose(uv, [[160.0, 225.8]])


def test_path_pixels_where_projected() -> None:
    xy = np.array([[1.0, 0.0], [1.8, 0.0]])
    img = render_path_image(xy)
    assert img.shape == (128, 320)
    assert set(np.unique(img)) <= {0, 255}
    rows, cols = np.nonzero(img)
    # The line runs vertically at u = 160 between v = 178.8 and 225.8 (crop top 112).
    assert abs(cols.mean() - 160) < 1.0
    assert rows.min() + 112 <= 179 + 3 and rows.max() + 112 >= 225 - 3
    width = np.count_nonzero(img[200 - 112])
    assert 5 <= width <= 8


def test_empty_path_renders_black() -> None:
    assert not render_path_image(np.full((9, 2), np.nan)).any()
    assert not render_path_image(np.array([[-1.0, 0.0]])).any()


def test_camera_config_changes_projection() -> None:
    cam = CameraConfig(focal_px=230.0, cx_px=100.0)
    np.testing.assert_allclose(project_path(np.array([[1.0, 0.1]]), cam), [[77.0, 172.9]])
