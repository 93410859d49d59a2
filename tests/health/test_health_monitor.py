"""The monitor's content checks, fed messages directly: black and saturated frames, a
partly blinded scan, runs and the spans they make."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data.config import HealthConfig
from paad_data.health.monitor import Monitor, Runs

_NS = 1_000_000_000
P = _NS // 30


def _jpeg(image: np.ndarray) -> memoryview:
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
    assert ok
    return memoryview(data.tobytes())


def _report(mon: Monitor) -> list[dict]:  # type: ignore[type-arg]
    h = mon.report(mode_times=[0], mode_auto=[True], ages=None, max_age_ns={}, drops={},
                   n_ticks=0, drop_runs=[], end_ns=10 * _NS)
    return list(h["findings"])


def test_black_and_saturated_frames_are_found_and_timed() -> None:
    rng = np.random.default_rng(0)
    mon = Monitor(HealthConfig(), {"camera": "/cam"})
    black = _jpeg(np.zeros((240, 320, 3), np.uint8))
    white = _jpeg(np.full((240, 320, 3), 255, np.uint8))
    for i in range(90):
        if 30 <= i < 45:
            frame = black
        elif 60 <= i < 66:
            frame = white
        else:
            frame = _jpeg(rng.integers(0, 255, (240, 320, 3), dtype=np.uint8))
        mon.observe("camera", i * P, i * P + 1000, i * P, frame)
    found = {f["kind"]: f for f in _report(mon)}
    assert found["camera_black"]["start_ns"] == 30 * P
    assert found["camera_black"]["end_ns"] == 45 * P
    assert found["camera_saturated"]["start_ns"] == 60 * P
    assert found["camera_saturated"]["end_ns"] == 66 * P
    # the black frame repeats, but for 0.47 s: under frozen_camera_s
    assert "camera_frozen" not in found
    assert mon.frames_decoded < 40  # only small frames (and the first) were decoded


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 1.0), st.integers(0, 1080))
def test_a_scan_is_blinded_when_its_blind_share_passes_the_threshold(share: float,
                                                                     at: int) -> None:
    """A contiguous blind sector (inf) anywhere: the 16 probes never miss a blinded scan."""
    n = 1081
    blind = round(share * n)
    ranges = np.full(n, 2.0, np.float32)
    idx = (at + np.arange(blind)) % n
    ranges[idx] = np.inf
    mon = Monitor(HealthConfig(blinded_lidar_s=0.01), {"lidar": "/scan"})
    for i in range(4):
        r = ranges + np.float32(0.001 * i)  # not identical scans
        r[idx] = np.inf
        mon.observe("lidar", i * _NS // 40, 0, i * _NS // 40,
                    SimpleNamespace(ranges=r, range_max=30.0))
    kinds = [f["kind"] for f in _report(mon)]
    assert ("lidar_blinded" in kinds) == (blind >= 0.9 * n)


def test_runs_keep_only_long_ones_and_answer_while_open() -> None:
    runs = Runs(min_ns=10)
    for t, on in [(0, False), (1, True), (5, True), (8, False), (20, True), (35, True)]:
        runs.step(t, on)
    assert runs.spans() == []  # 1..8 is 7 ns: too short; 20.. is still open
    assert runs.holds(30)  # open for 15 ns already
    runs.finish(period_ns=5)
    assert runs.spans() == [(20, 40, 2)]
    assert not runs.holds(40) and runs.holds(20) and not runs.holds(3)


@pytest.mark.parametrize("changes", [2, 3])
def test_flapping_needs_enough_changes_within_the_window(changes: int) -> None:
    mon = Monitor(HealthConfig(), {"mode": "/mode"})
    times = [0, 1 * _NS] + [1 * _NS + k * _NS // 10 for k in range(1, changes + 1)] + [5 * _NS]
    auto = [True, True] + [k % 2 == 0 for k in range(1, changes + 1)] + [changes % 2 == 0]
    h = mon.report(mode_times=times, mode_auto=auto, ages=None, max_age_ns={}, drops={},
                   n_ticks=0, drop_runs=[], end_ns=6 * _NS)
    flaps = [f for f in h["findings"] if f["kind"] == "mode_flapping"]
    assert len(flaps) == (changes >= 3)


def test_a_camera_black_from_the_start_is_found() -> None:
    mon = Monitor(HealthConfig(frozen_camera_s=100.0), {"camera": "/cam"})
    rng = np.random.default_rng(1)
    for i in range(60):  # dark sensor noise: not identical frames, all tiny
        frame = _jpeg(rng.integers(0, 6, (240, 320, 3), dtype=np.uint8))
        mon.observe("camera", i * P, i * P, i * P, frame)
    (found,) = _report(mon)
    assert found["kind"] == "camera_black" and found["start_ns"] == 0
    assert found["end_ns"] == 60 * P  # open at the end: one period past the last frame
