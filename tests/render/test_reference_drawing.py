"""The path image against the PAAD reference's own drawing of the same plan: its formula
(REFERENCE.md) written out here, drawn with Pillow as the reference draws it."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image, ImageDraw

from paad_data.config import CameraConfig
from paad_data.model.mirror import mirror_path_image
from paad_data.render import mirror_sample_arrays, render_path_image

W, H, F, CAM_H, TOP = 320, 240, 460.0, 0.23, 112


def reference_drawing(plan: np.ndarray) -> np.ndarray:
    """The reference: u = W/2 - f*y/x, v = H/2 + f*0.23/x over the plan's points (those
    ahead of the camera: the reference's |x| would mirror the others), joined by a white
    6 px line with curved joints on a black 320 x 240 L image, cropped to rows 112..239."""
    image = Image.new("L", (W, H))
    points = []
    for x, y in np.asarray(plan, dtype=np.float64):
        if np.isfinite(x) and np.isfinite(y) and x > 0.05:
            points.append((W / 2 - F * y / x, H / 2 + F * CAM_H / x))
    if len(points) > 1:
        ImageDraw.Draw(image).line(points, fill="white", width=6, joint="curve")
    return np.asarray(image.crop((0, TOP, W, H)))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    on_a, on_b = a > 0, b > 0
    union = np.count_nonzero(on_a | on_b)
    return 1.0 if union == 0 else np.count_nonzero(on_a & on_b) / union


def random_plans(n: int, seed: int) -> list[np.ndarray]:
    """MPC-like plans: 9 points 0.1-0.3 m apart from 0.2-1.0 m ahead, curving either way, some
    shorter (NaN rows past the end), as float32 as the shards store them. The image
    shows the ground from 0.88 m ahead: most plans start below it."""
    rng = np.random.default_rng(seed)
    plans = []
    for _ in range(n):
        heading = np.cumsum(rng.normal(0, 0.15, 9)) + rng.normal(0, 0.3)
        step = rng.uniform(0.1, 0.3)
        x = rng.uniform(0.2, 1.0) + np.cumsum(step * np.cos(heading))
        y = rng.normal(0, 0.15) + np.cumsum(step * np.sin(heading))
        plan = np.stack([x, y], axis=1).astype(np.float32)
        if rng.random() < 0.2:
            plan[rng.integers(2, 9):] = np.nan
        plans.append(plan)
    return plans


EDGE_CASES = {
    "behind the camera": np.array([[-0.4, 0.1], [-0.2, 0.05], [0.0, 0.0], [0.3, -0.02],
                                   [0.5, -0.05], [0.7, -0.1]], np.float32),
    "leaves the image": np.array([[0.3, 0.0], [0.5, 0.4], [0.6, 1.2], [0.7, 2.5]], np.float32),
    "leaves at the bottom": np.array([[0.06, 0.0], [0.3, 0.05], [0.6, 0.1]], np.float32),
    "just ahead of min_x": np.array([[0.0501, 0.3], [0.4, 0.0], [0.8, 0.0]], np.float32),
    "single point": np.array([[0.8, 0.1]], np.float32),
    "one point ahead": np.array([[-0.5, 0.0], [0.9, 0.1]], np.float32),
    "nan rows": np.array([[0.5, 0.0], [0.7, 0.02], [np.nan, np.nan]], np.float32),
    "straight ahead": np.array([[0.2 + 0.2 * k, 0.0] for k in range(9)], np.float32),
}


def test_random_plans_match_the_reference_drawing() -> None:
    plans = random_plans(400, seed=7)
    scores = [iou(render_path_image(p), reference_drawing(p)) for p in plans]
    same = sum(np.array_equal(render_path_image(p), reference_drawing(p)) for p in plans)
    assert min(scores) >= 0.98
    assert same >= 0.9 * len(plans)
    assert sum(bool(reference_drawing(p).any()) for p in plans) > 0.8 * len(plans)


@pytest.mark.parametrize("case", sorted(EDGE_CASES))
def test_edge_cases_match_the_reference_drawing(case: str) -> None:
    plan = EDGE_CASES[case]
    ours, theirs = render_path_image(plan), reference_drawing(plan)
    assert ours.shape == (H - TOP, W) and ours.dtype == np.uint8
    assert set(np.unique(ours).tolist()) <= {0, 255}
    assert iou(ours, theirs) >= 0.98


def test_a_single_point_draws_nothing_as_in_pillow() -> None:
    assert not render_path_image(EDGE_CASES["single point"]).any()
    assert not render_path_image(EDGE_CASES["one point ahead"]).any()


def test_far_off_image_vertices_keep_the_visible_pixels() -> None:
    # A point a hair ahead of min_x projects hundreds of thousands of pixels away, where
    # Pillow's rasteriser is no longer exact: the visible part must be that of the same
    # line drawn to a point on it that Pillow handles (u = -5000).
    plan = np.array([[1.0, 0.0], [1.5, 0.0], [0.0500001, 40.0]], np.float32)
    (u1, v1), (u2, v2) = [(W / 2 - F * y / x, H / 2 + F * CAM_H / x)
                          for x, y in plan[1:].astype(np.float64)]
    t = (-5000.0 - u1) / (u2 - u1)
    image = Image.new("L", (W, H))
    ImageDraw.Draw(image).line(
        [(W / 2, H / 2 + F * CAM_H / 1.0), (u1, v1), (u1 + t * (u2 - u1), v1 + t * (v2 - v1))],
        fill=255, width=6, joint="curve")
    expected = np.asarray(image.crop((0, TOP, W, H)))
    ours = render_path_image(plan)
    assert expected.any()
    assert iou(ours, expected) >= 0.98


def test_mirrored_rows_are_drawn_from_the_negated_plan() -> None:
    camera = CameraConfig()
    image = np.zeros((H, W, 3), np.uint8)
    lidar = np.arange(1081, dtype=np.float32)
    plans = random_plans(200, seed=11)
    different = 0
    for plan in plans:
        negated = plan * np.array([1.0, -1.0], np.float32)
        theirs = reference_drawing(negated)
        _, mirrored, xy, _ = mirror_sample_arrays(image, plan, lidar, camera)
        assert np.array_equal(xy, negated, equal_nan=True)
        assert iou(mirrored, theirs) >= 0.98
        assert np.array_equal(mirror_path_image(plan, camera), mirrored)
        different += not np.array_equal(mirrored, render_path_image(plan)[:, ::-1])
    # Redrawing is not flipping: Pillow's wide line is not mirror-symmetric.
    assert different > 0
