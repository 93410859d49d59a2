"""The cv2 line plotter: nice ticks, series drawn inside the axes, legend, PNG output."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from paad_data.errors import UsageError
from paad_data.viz.figures import learning_curve, pr_curve, score_densities
from paad_data.viz.plot import LinePlot, nice_ticks


@given(st.floats(-1e6, 1e6), st.floats(1e-3, 1e6), st.integers(3, 10))
def test_nice_ticks_cover_the_range_with_round_steps(lo: float, span: float, n: int) -> None:
    hi = lo + span
    ticks = nice_ticks(lo, hi, n)
    assert 2 <= len(ticks) <= 2 * n
    assert all(lo - 1e-6 * span <= t <= hi + 1e-6 * span for t in ticks)
    steps = np.diff(ticks)
    assert np.allclose(steps, steps[0], rtol=1e-6)
    mantissa = steps[0] / 10 ** math.floor(math.log10(steps[0]))
    assert any(math.isclose(mantissa, m, rel_tol=1e-6) for m in (1, 2, 5, 10))
    assert ticks[1] - ticks[0] <= span  # a tick spacing no wider than the range


def test_series_are_drawn_in_their_colours_inside_the_axes() -> None:
    plot = LinePlot("t", "x", "y", size=(400, 300), xlim=(0, 1), ylim=(0, 1))
    plot.line([0, 1], [0, 1], "up", colour=(0, 0, 255), thickness=3)
    plot.line([0, 1], [1, 0], "down", colour=(255, 0, 0), thickness=3)
    img = plot.render()
    assert img.shape == (300, 400, 3)
    red = (img[:, :, 2] > 200) & (img[:, :, 0] < 60) & (img[:, :, 1] < 60)
    blue = (img[:, :, 0] > 200) & (img[:, :, 2] < 60) & (img[:, :, 1] < 60)
    assert red.sum() > 300 and blue.sum() > 300
    rows, cols = np.nonzero(red)
    # "up" rises to the right: its rightmost pixels sit higher than its leftmost.
    assert rows[cols > np.percentile(cols, 90)].mean() < rows[cols < np.percentile(cols, 10)].mean()


def test_points_outside_the_limits_stay_outside_the_margin() -> None:
    plot = LinePlot(size=(300, 200), xlim=(0, 1), ylim=(0, 1))
    plot.line([0.5, 5.0], [0.5, 0.5], colour=(0, 0, 255))
    img = plot.render()
    assert not ((img[:, -10:, 2] > 200) & (img[:, -10:, 0] < 60)).any()


def test_nan_breaks_a_line_and_mismatched_series_are_refused() -> None:
    img = LinePlot(xlim=(0, 2), ylim=(0, 1)).line([0, 1, 2], [0.5, np.nan, 0.5]).render()
    assert img.dtype == np.uint8
    with pytest.raises(ValueError, match="2 x values but 3"):
        LinePlot().line([0, 1], [0, 1, 2])


def test_figures_write_readable_pngs(tmp_path) -> None:
    curve = learning_curve([1, 2, 3], {"BCE": [0.7, 0.5, 0.4], "PR-AUC": [0.3, 0.6, 0.8]},
                           tmp_path / "lc.png")
    pr = pr_curve({"test": (np.array([1.0, 0.8, 0.5]), np.array([0.0, 0.5, 1.0]))},
                  tmp_path / "pr.png")
    grid = np.linspace(0.01, 0.99, 50)
    dens = score_densities(grid, np.exp(-grid * 5), np.exp(-(1 - grid) * 5), tmp_path / "d.png")
    for path in (curve, pr, dens):
        img = cv2.imread(str(path))
        assert img is not None and img.shape[2] == 3 and img.std() > 5
    assert not list(tmp_path.glob(".tmp-*"))


def test_an_unwritable_folder_is_a_usage_error(tmp_path) -> None:
    with pytest.raises(UsageError, match="cannot write"):
        LinePlot().line([0, 1], [0, 1]).save(tmp_path / "missing" / "x.png")
