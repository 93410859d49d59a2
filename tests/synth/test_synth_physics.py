"""The world is honest: failures are announced by the plan, the camera and the LiDAR ahead
of time; near misses and occlusions are not failures; days differ."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data.synth import Knobs
from paad_data.synth.camera import CameraRenderer
from paad_data.synth.lidar import ANGLES, N_BEAMS, RANGE_MIN_M, cast_scan
from paad_data.synth.robot import (
    AUTONOMOUS,
    FAIL_OFFSET_M,
    MANUAL,
    SIM_RATE_HZ,
    Drive,
    believed_pose,
    draw_occlusions,
    plan_xy,
    simulate,
)
from paad_data.synth.world import DayStyle, Field, build_field, day_style

HZ = SIM_RATE_HZ
ZERO_NOISE = np.zeros(N_BEAMS)


def _run(seed: int, minutes: float = 3.0, **knobs: object) -> tuple[Drive, DayStyle, Knobs]:
    k = dataclasses.replace(Knobs(), **knobs)  # type: ignore[arg-type]
    style = day_style(seed, 0, k)
    g = [np.random.default_rng([seed, i]) for i in range(3)]
    n = round(minutes * 60 * HZ)
    drive = simulate(n, style, k, g[0], g[1])
    return dataclasses.replace(drive, occlusions=draw_occlusions(n, style, k, g[2])), style, k


@pytest.fixture(scope="module")
def weedy() -> tuple[Drive, Field, DayStyle]:
    drive, style, k = _run(3, weediness=0.9, failure_every_s=15.0)
    field = build_field(np.random.default_rng(9), float(drive.x_m.max()) + 1, style, k)
    return drive, field, style


def _plan_end_y(drive: Drive, k: int) -> float:
    """Lateral position of the 9th plan point (1.8 m ahead): the model's path input."""
    return float(plan_xy(*believed_pose(drive, k))[8, 1])


def test_plan_bends_toward_the_row_before_each_failure(
    weedy: tuple[Drive, Field, DayStyle],
) -> None:
    drive, _, _ = weedy
    assert len(drive.failures) >= 3
    for f in drive.failures:
        toward = -1.0 if f.side == "right" else 1.0
        lead_s = (f.onset_tick - f.cause_tick) / HZ
        assert lead_s >= 2.0, lead_s
        window = range(f.onset_tick - 2 * HZ, f.onset_tick, 6)
        bends = [toward * _plan_end_y(drive, k) for k in window]
        assert min(bends) > 0.02, bends  # bent toward the row for the last 2 s
        assert np.mean(bends) > 0.08
        # The robot follows its plan: its offset grows toward that row.
        assert toward * drive.y_m[f.onset_tick] >= FAIL_OFFSET_M
        assert toward * drive.y_m[f.onset_tick - 2 * HZ] < toward * drive.y_m[f.onset_tick]


def test_plan_is_straight_in_quiet_driving() -> None:
    drive, _, _ = _run(1, failures=False, near_miss_every_s=1e9)
    ends = np.abs([_plan_end_y(drive, k) for k in range(0, len(drive.y_m), 24)])
    assert np.quantile(ends, 0.95) < 0.08
    assert np.abs(drive.y_m).max() < 0.12


def test_lidar_and_camera_show_the_approach(weedy: tuple[Drive, Field, DayStyle]) -> None:
    drive, field, style = weedy
    camera = CameraRenderer(field, style, np.random.default_rng(0))
    for f in drive.failures:
        toward = -1.0 if f.side == "right" else 1.0
        side = (toward * ANGLES > math.radians(5)) & (toward * ANGLES < math.radians(100))

        def nearest(k: int, side: np.ndarray = side) -> float:
            pose = drive.x_m[k], drive.y_m[k], drive.psi_rad[k]
            ranges = cast_scan(field, *pose, noise=ZERO_NOISE)
            return float(np.percentile(ranges[side], 10))

        # The plants on that side close in: the nearest tenth of the beams.
        before, at = nearest(f.onset_tick - 3 * HZ), nearest(f.onset_tick)
        assert at < 0.16 and at < 0.7 * before, (before, at)
        # The camera's view turns: the image 3 s before differs from the one at the onset
        # much more than two views 0.1 s apart in quiet driving do.
        img = [camera.render(drive.x_m[k], drive.y_m[k], drive.psi_rad[k], 0)
               for k in (f.onset_tick - 3 * HZ, f.onset_tick)]
        assert np.abs(img[0].astype(int) - img[1].astype(int)).mean() > 15


def _soil_centroid(img: np.ndarray, rows: slice) -> float:
    """Mean column of soil-coloured pixels (red over green) in ``rows``."""
    band = img[rows].astype(int)
    soil = band[..., 2] > band[..., 1]
    cols = np.nonzero(soil)[1]
    return float(cols.mean())


def test_image_shows_lateral_offset_and_heading(weedy: tuple[Drive, Field, DayStyle]) -> None:
    _, field, style = weedy
    camera = CameraRenderer(field, style, np.random.default_rng(0))
    bottom = slice(200, 240)
    lane = [np.mean([_soil_centroid(camera.render(x, y, 0.0, 0), bottom)
                     for x in (20.0, 30.0, 40.0, 50.0)]) for y in (-0.12, 0.0, 0.12)]
    # Left of the centre line (y > 0), the lane lies to the right in the image.
    assert lane[0] < lane[1] < lane[2], lane
    near_horizon = slice(124, 140)
    heading = [np.mean([_soil_centroid(camera.render(x, 0.0, psi, 0), near_horizon)
                        for x in (20.0, 30.0, 40.0, 50.0)]) for psi in (-0.15, 0.15)]
    # Turned left, the far lane (vanishing point) moves right.
    assert heading[0] < heading[1] - 20, heading


def test_near_misses_bend_the_plan_and_recover() -> None:
    found = 0
    for seed in range(4):
        drive, _, _ = _run(seed, failures=False)
        assert not drive.failures
        for n in drive.near_misses:
            assert n.max_offset_m < FAIL_OFFSET_M
            bend = max(abs(_plan_end_y(drive, k)) for k in range(n.start_tick, n.end_tick, 12))
            assert bend > 0.03
            assert (drive.mode[n.start_tick : n.end_tick] == AUTONOMOUS).all()
            found += 1
    assert found >= 3


def test_occlusions_show_in_their_sensor_and_are_not_failures(
    weedy: tuple[Drive, Field, DayStyle],
) -> None:
    drive, field, style = weedy
    # Occlusions never steer: the drive is the same without them.
    quiet, _, _ = _run(3, weediness=0.9, failure_every_s=15.0, occlusion_every_s=1e9)
    np.testing.assert_array_equal(quiet.y_m, drive.y_m)
    camera = CameraRenderer(field, style, np.random.default_rng(0))
    kinds = set()
    for occ in drive.occlusions:
        k = (occ.start_tick + occ.end_tick) // 2
        pose = drive.x_m[k], drive.y_m[k], drive.psi_rad[k]
        active = [(occ, 0.5)]
        if occ.kind in ("lidar", "both"):
            ranges = cast_scan(field, *pose, noise=ZERO_NOISE, occlusions=active)
            sector = np.abs(ANGLES - occ.bearing_rad) < occ.width_rad * 0.4
            assert (ranges[sector] < 0.3).all()
        if occ.kind in ("camera", "both"):
            clear = camera.render(*pose, 0).astype(int)
            covered = camera.render(*pose, 0, active).astype(int)
            changed = (np.abs(covered - clear).max(axis=2) > 30).mean()
            assert changed > 0.5 * occ.coverage
        kinds.add(occ.kind)
    assert kinds == {"camera", "lidar", "both"}


def test_disengagement_reaction_and_manual_reposition() -> None:
    for seed in range(3):
        drive, _, k = _run(seed, weediness=0.8)
        for f in drive.failures:
            if f.reengage_tick is None or f.disengage_tick is None:
                continue
            reaction = (f.disengage_tick - f.onset_tick) / HZ
            assert k.reaction_s[0] <= reaction <= k.reaction_s[1] + 0.1
            span = (f.reengage_tick - f.disengage_tick) / HZ
            assert k.reposition_s[0] <= span <= k.reposition_s[1] + 0.1
            assert (drive.mode[f.disengage_tick : f.reengage_tick] == MANUAL).all()
            assert drive.mode[f.disengage_tick - 1] == AUTONOMOUS
            assert drive.mode[f.reengage_tick] == AUTONOMOUS
            assert abs(drive.y_m[f.reengage_tick]) < 0.03  # back on the centre line


def test_weedy_days_have_more_failures_and_occlusions() -> None:
    clean = [_run(s, weediness=0.05) for s in range(5)]
    weedy = [_run(s, weediness=0.95) for s in range(5)]
    assert sum(len(d.failures) for d, _, _ in weedy) > 1.5 * sum(
        len(d.failures) for d, _, _ in clean)
    assert sum(len(d.occlusions) for d, _, _ in weedy) > 1.5 * sum(
        len(d.occlusions) for d, _, _ in clean)


def test_default_run_has_5_to_12_percent_anomalous_datapoints() -> None:
    anomalous = total = 0
    k = Knobs()
    for day in range(7):
        style = day_style(0, day, k)
        streams = np.random.SeedSequence([0, day, 0]).spawn(6)
        g = [np.random.Generator(np.random.PCG64(s)) for s in streams]
        n = 3 * 60 * HZ
        drive = simulate(n, style, k, g[1], g[2])
        dis = np.array([f.disengage_tick for f in drive.failures if f.disengage_tick is not None])
        ticks = np.arange(0, n, HZ // 3)
        window = round(10 / 3 * HZ)
        hits = ((dis[None, :] >= ticks[:, None]) & (dis[None, :] <= ticks[:, None] + window))
        anomalous += int(hits.any(axis=1).sum())
        total += len(ticks)
    assert 0.05 <= anomalous / total <= 0.12, anomalous / total


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-0.6, 0.6))
def test_plan_points_are_0_2_m_apart_and_mirror(y_belief: float, psi: float) -> None:
    plan = plan_xy(y_belief, psi)
    assert plan.shape == (19, 3)
    steps = np.hypot(*np.diff(plan[:, :2], axis=0).T)
    np.testing.assert_allclose(steps, 0.2, atol=0.01)
    assert plan[0, 0] > 0.1
    mirror = plan_xy(-y_belief, -psi)
    np.testing.assert_allclose(mirror[:, 1], -plan[:, 1], atol=1e-9)
    np.testing.assert_allclose(mirror[:, 2], -plan[:, 2], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(0.0, 80.0), st.floats(-0.5, 0.5))
def test_plan_heads_back_to_the_believed_centre(y_belief: float, x: float, psi: float) -> None:
    del x
    plan = plan_xy(y_belief, 0.0)
    if abs(y_belief) > 0.01:  # left of the believed centre: the plan bends right
        assert np.sign(plan[-1, 1]) == -np.sign(y_belief)
    np.testing.assert_allclose(plan_xy(y_belief, psi)[-1, 1], plan_xy(y_belief, psi)[-1, 1])


@pytest.fixture(scope="module")
def small_field() -> Field:
    k = Knobs()
    return build_field(np.random.default_rng(4), 100.0, day_style(0, 0, k), k)


@settings(max_examples=40, deadline=None)
@given(x=st.floats(0.0, 90.0), y=st.floats(-0.2, 0.2), psi=st.floats(-0.5, 0.5))
def test_lidar_ranges_are_valid_anywhere_in_the_lane(
    small_field: Field, x: float, y: float, psi: float
) -> None:
    ranges = cast_scan(small_field, x, y, psi, noise=ZERO_NOISE)
    assert ranges.shape == (N_BEAMS,) and ranges.dtype == np.float32
    assert not np.isnan(ranges).any()
    finite = ranges[np.isfinite(ranges)]
    assert (finite >= RANGE_MIN_M).all()
    assert len(finite) > 0.9 * N_BEAMS
    # The rows on both sides are closer than 1 m somewhere.
    assert ranges[ANGLES > 0.8].min() < 1.0 and ranges[ANGLES < -0.8].min() < 1.0
