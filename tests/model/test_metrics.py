"""Average precision, F1, the PR curve and score densities agree with scikit-learn."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import average_precision_score, f1_score
from sklearn.metrics import precision_recall_curve as sk_pr_curve

from paad_data.model.metrics import average_precision, f1_at, precision_recall_curve, score_density

# Scores on a coarse grid, so that ties (which the definitions must handle alike) are common.
scores = st.lists(st.integers(0, 20).map(lambda i: i / 20), min_size=2, max_size=200)


@settings(max_examples=150, deadline=None)
@given(scores, st.randoms(use_true_random=False))
def test_average_precision_equals_sklearn(values: list[float], rnd) -> None:
    y = np.array([rnd.random() < 0.3 for _ in values])
    s = np.array(values)
    if not y.any():
        assert math.isnan(average_precision(y, s))
        return
    assert average_precision(y, s) == pytest.approx(average_precision_score(y, s), abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(scores, st.randoms(use_true_random=False))
def test_f1_equals_sklearn(values: list[float], rnd) -> None:
    y = np.array([rnd.random() < 0.3 for _ in values])
    s = np.array(values)
    expected = f1_score(y, s > 0.5, zero_division=0.0)
    assert f1_at(y, s) == pytest.approx(expected, abs=1e-12)


def test_pr_curve_equals_sklearn_reversed() -> None:
    rng = np.random.default_rng(3)
    y = rng.random(500) < 0.2
    s = np.round(rng.random(500) * 0.7 + y * 0.3, 2)
    precision, recall, thresholds = precision_recall_curve(y, s)
    sk_p, sk_r, sk_t = sk_pr_curve(y, s)
    # scikit-learn stops once full recall is reached; ours runs on to the lowest score.
    k = len(sk_t)
    assert np.allclose(precision[: k + 1], sk_p[::-1])
    assert np.allclose(recall[: k + 1], sk_r[::-1])
    assert np.allclose(thresholds[:k], sk_t[::-1])
    assert np.all(np.diff(recall) >= 0)


def test_metrics_over_matrices_flatten_every_step() -> None:
    y = np.array([[0, 1, 1], [0, 0, 1]])
    s = np.array([[0.1, 0.9, 0.4], [0.6, 0.2, 0.8]])
    assert average_precision(y, s) == pytest.approx(average_precision_score(y.ravel(), s.ravel()))
    assert f1_at(y, s) == pytest.approx(f1_score(y.ravel(), s.ravel() > 0.5))


def test_density_lives_on_the_unit_interval_and_integrates_to_one() -> None:
    rng = np.random.default_rng(0)
    p = 1 / (1 + np.exp(-rng.normal(-2.0, 1.0, 5000)))
    grid = np.linspace(1e-4, 1 - 1e-4, 20001)
    d = score_density(p, grid)
    assert np.all(d >= 0)
    assert np.trapezoid(d, grid) == pytest.approx(1.0, abs=0.02)
    assert grid[np.argmax(d)] < 0.3  # the mass sits where the scores are
