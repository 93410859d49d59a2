"""The fast paths change nothing: scans cast and frames projected a block at a time equal
those made one at a time, a brute-force ray cast agrees with the LiDAR, and recordings
written by several processes equal those written by one."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from paad_data.synth import Knobs, generate, synthesize
from paad_data.synth import camera as camera_module
from paad_data.synth.camera import CameraRenderer
from paad_data.synth.lidar import ANGLES, LIDAR_AHEAD_M, N_BEAMS, WINDOW_M, cast_scan, cast_scans
from paad_data.synth.robot import Occlusion
from paad_data.synth.world import build_field, day_style

KNOBS = Knobs(weediness=0.8)


def _field(seed: int = 2):  # type: ignore[no-untyped-def]
    style = day_style(seed, 0, KNOBS)
    return build_field(np.random.default_rng(seed), 30.0, style, KNOBS), style


def _poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([np.linspace(0.0, 20.0, n), rng.uniform(-0.15, 0.15, n),
                     rng.uniform(-0.3, 0.3, n)], axis=1)


def test_a_block_of_scans_equals_scans_cast_one_by_one() -> None:
    field, _ = _field()
    poses = _poses(37)
    noise = np.random.default_rng(1).normal(0.0, 0.008, (len(poses), N_BEAMS))
    leaf = Occlusion(kind="lidar", start_tick=0, end_tick=10, side=1, coverage=0.5,
                     bearing_rad=0.2, width_rad=0.6)
    occlusions = [[(leaf, 0.5)] if k % 5 == 0 else [] for k in range(len(poses))]
    block = cast_scans(field, poses, noise=noise, occlusions=occlusions)
    for k, pose in enumerate(poses):
        x, y, psi = (float(v) for v in pose)
        one = cast_scan(field, x, y, psi, noise=noise[k], occlusions=occlusions[k])
        np.testing.assert_array_equal(block[k], one)


def test_the_scan_agrees_with_a_brute_force_ray_cast() -> None:
    field, _ = _field()
    for x, y, psi in _poses(5, seed=3).tolist():
        ranges = cast_scan(field, x, y, psi, noise=np.zeros(N_BEAMS))
        lx, ly = x + LIDAR_AHEAD_M * math.cos(psi), y + LIDAR_AHEAD_M * math.sin(psi)
        near = (field.circ_x >= lx + WINDOW_M[0]) & (field.circ_x < lx + WINDOW_M[1])
        cx, cy, r = field.circ_x[near] - lx, field.circ_y[near] - ly, field.circ_r[near]
        # Every beam against every circle: the nearest entry point of the ray.
        ux, uy = np.cos(ANGLES + psi)[:, None], np.sin(ANGLES + psi)[:, None]
        along = ux * cx + uy * cy
        across2 = (cx**2 + cy**2) - along**2
        entry = along - np.sqrt(np.maximum(r**2 - across2, 0.0))
        hits = np.where((across2 <= r**2) & (along > 0) & (np.hypot(cx, cy) > r + 0.02),
                        entry, np.inf).min(axis=1)
        plants = np.isfinite(hits) & (hits < 6.0)
        assert plants.sum() > 50
        np.testing.assert_allclose(ranges[plants], hits[plants], atol=1e-4)


def test_frames_rendered_in_a_block_equal_frames_rendered_one_by_one() -> None:
    field, style = _field()
    poses = _poses(9, seed=4)
    leaf = Occlusion(kind="camera", start_tick=0, end_tick=10, side=-1, coverage=0.6,
                     bearing_rad=0.0, width_rad=0.5)
    occlusions = [[(leaf, 0.4)] if k == 3 else [] for k in range(len(poses))]
    camera = CameraRenderer(field, style, np.random.default_rng(5))
    block = camera.render_many(poses, range(len(poses)), occlusions)
    for k, pose in enumerate(poses):
        x, y, psi = (float(v) for v in pose)
        np.testing.assert_array_equal(block[k], camera.render(x, y, psi, k, occlusions[k]))
    assert block[0].std() > 10 and not np.array_equal(block[0], block[1])


@pytest.mark.parametrize("draft", [False, True])
def test_stroke_groups_equal_every_stroke_projected_on_its_own(draft: bool) -> None:
    """The block's broadcast projection draws the very polylines that projecting every
    stroke of the field from each view (``_project``, one stroke per row) gives."""
    field, style = _field()
    poses = _poses(12, seed=6)
    camera = CameraRenderer(field, style, np.random.default_rng(5), draft=draft)
    psi = poses[:, 2]
    cos = np.array([math.cos(p) for p in psi.tolist()])
    sin = np.array([math.sin(p) for p in psi.tolist()])
    views = camera_module._Views(poses[:, 0] + camera_module.CAMERA_AHEAD_M * cos,
                                 poses[:, 1] + camera_module.CAMERA_AHEAD_M * sin, cos, sin)
    groups = camera._stroke_groups(views)
    lo_m, hi_m = camera_module.WINDOW_M
    for k in range(len(poses)):
        strokes = np.flatnonzero((field.base_x >= views.cx[k] + lo_m)
                                 & (field.base_x < views.cx[k] + hi_m))
        which = np.full(len(strokes), k)
        ahead, u, v = camera._project(field.points[strokes], views, which)
        depth = np.add.reduce(ahead, axis=1) / 3
        seen = (ahead > camera_module.NEAR_M).all(axis=1) & (depth <= field.view_m[strokes])
        if draft:
            seen &= field.shade[strokes] == 0
        width_px = camera._cam.focal_px * field.width_m[strokes][seen] / depth[seen]
        bucket = np.searchsorted(camera_module._WIDTH_BUCKETS, width_px).clip(0, 8)
        shade = field.shade[strokes][seen]
        pts = np.stack([u[seen], v[seen]], axis=2).round().astype(np.int32)
        want = []  # in drawing order: by (width bucket, shade)
        for b, sh in sorted(set(zip(bucket.tolist(), shade.tolist(), strict=True))):
            lines = pts[(bucket == b) & (shade == sh)]
            want.append((camera._colours[b * 4 + sh], int(camera_module._WIDTH_BUCKETS[b]),
                         lines[:, ::2] if sh == 0 else lines))
        assert len(groups[k]) == len(want) > 3
        for (colour, width, lines), (colour_w, width_w, lines_w) in zip(groups[k], want,
                                                                          strict=True):
            assert (colour, width) == (colour_w, width_w)
            np.testing.assert_array_equal(np.asarray(lines), lines_w)


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_processes_write_the_same_recordings_as_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, start: str
) -> None:
    monkeypatch.setattr(generate, "_start_method", lambda: start)
    knobs = Knobs(draft_camera=True)
    one = synthesize(tmp_path / "one", days=2, recordings_per_day=1, minutes=0.1, fmt="bag",
                     seed=4, knobs=knobs, workers=1)
    two = synthesize(tmp_path / "two", days=2, recordings_per_day=1, minutes=0.1, fmt="bag",
                     seed=4, knobs=knobs, workers=2)
    assert [p.name for p in one] == [p.name for p in two]
    for a, b in zip(one, two, strict=True):
        assert a.read_bytes() == b.read_bytes()
        assert (a.parent / f"{a.name}.truth.json").read_bytes() == \
            (b.parent / f"{b.name}.truth.json").read_bytes()
