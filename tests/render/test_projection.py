"""The path projection against hand-computed pixels (REFERENCE.md formula)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data.config import CameraConfig
from paad_data.render import mirror_sample_arrays, project_path, render_path_image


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


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.3, 3.0), st.floats(-0.6, 0.6)), min_size=2, max_size=9
    )
)
def test_mirror_equals_flipped_image_within_one_column(points: list[tuple[float, float]]) -> None:
    xy = np.array(points, dtype=np.float32)
    image = np.zeros((240, 320, 3), np.uint8)
    lidar = np.arange(1081, dtype=np.float32)
    _, mirrored_path, mirrored_xy, mirrored_lidar = mirror_sample_arrays(
        image, xy, lidar
    )
    flipped = render_path_image(xy)[:, ::-1]
    assert np.array_equal(mirrored_xy[:, 1], -xy[:, 1])
    assert mirrored_lidar[0] == 1080
    assert within_one_column(mirrored_path, flipped)


def within_one_column(a: np.ndarray, b: np.ndarray) -> bool:
    """Every on-pixel of each image has an on-pixel of the other in its row, at most one
    column away (the outermost columns excepted: a one-column shift moves them off-image)."""

    def widen(img: np.ndarray) -> np.ndarray:
        on = img > 0
        out = on.copy()
        out[:, 1:] |= on[:, :-1]
        out[:, :-1] |= on[:, 1:]
        return out

    inner = np.s_[:, 1:-1]
    a_on, b_on = a[inner] > 0, b[inner] > 0
    return bool(not (a_on & ~widen(b)[inner]).any() and not (b_on & ~widen(a)[inner]).any())


def test_camera_config_changes_projection() -> None:
    cam = CameraConfig(focal_px=230.0, cx_px=100.0)
    np.testing.assert_allclose(project_path(np.array([[1.0, 0.1]]), cam), [[77.0, 172.9]])
