"""The paper's metrics over every (datapoint, step): average precision (PR-AUC) and F1 at
0.5, the precision-recall curve, and score densities by Gaussian KDE on logit scores.

Pure numpy; the definitions follow scikit-learn's ``average_precision_score`` and
``f1_score`` (the tests check them against it).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

_F64 = npt.NDArray[np.float64]
EPS = 1e-6


def _sorted_counts(y_true: npt.ArrayLike, scores: npt.ArrayLike) -> tuple[_F64, _F64, _F64]:
    """Cumulative true and false positives at each distinct score, from the highest down."""
    y = np.asarray(y_true).reshape(-1).astype(bool)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if y.shape != s.shape:
        raise ValueError(f"{y.size} labels but {s.size} scores")
    order = np.argsort(-s, kind="mergesort")
    s, y = s[order], y[order]
    last = np.r_[np.flatnonzero(np.diff(s)), s.size - 1]
    tps = np.cumsum(y)[last].astype(np.float64)
    fps = (last + 1.0) - tps
    return tps, fps, s[last]


def precision_recall_curve(
    y_true: npt.ArrayLike, scores: npt.ArrayLike
) -> tuple[_F64, _F64, _F64]:
    """``(precision, recall, thresholds)`` with thresholds decreasing; the curve starts at
    recall 0 with precision 1, as scikit-learn's (reversed) does."""
    tps, fps, thresholds = _sorted_counts(y_true, scores)
    if not tps.size or tps[-1] == 0:
        return np.array([1.0]), np.array([0.0]), np.array([])
    precision = tps / (tps + fps)
    recall = tps / tps[-1]
    return np.r_[1.0, precision], np.r_[0.0, recall], thresholds


def average_precision(y_true: npt.ArrayLike, scores: npt.ArrayLike) -> float:
    """Area under the step-wise PR curve: sum of (R_n - R_{n-1}) * P_n; NaN without positives."""
    tps, fps, _ = _sorted_counts(y_true, scores)
    if not tps.size or tps[-1] == 0:
        return math.nan
    precision = tps / (tps + fps)
    recall = tps / tps[-1]
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))


def f1_at(y_true: npt.ArrayLike, scores: npt.ArrayLike, threshold: float = 0.5) -> float:
    """F1 of the decision ``score > threshold`` (failure more likely than normal); 0 when
    there is neither a predicted nor a true positive (scikit-learn's zero_division=0)."""
    y = np.asarray(y_true).reshape(-1).astype(bool)
    pred = np.asarray(scores, dtype=np.float64).reshape(-1) > threshold
    tp = float(np.sum(y & pred))
    denominator = float(np.sum(y) + np.sum(pred))
    return 2.0 * tp / denominator if denominator else 0.0


def logit(p: npt.ArrayLike) -> _F64:
    q = np.clip(np.asarray(p, dtype=np.float64), EPS, 1.0 - EPS)
    return np.log(q) - np.log1p(-q)


def score_density(scores: npt.ArrayLike, grid: npt.ArrayLike, bins: int = 2048) -> _F64:
    """Density on [0, 1] of probabilities: a Gaussian KDE of their logits (Scott's rule)
    carried back by the change of variables f(p) = g(logit p) / (p (1 - p)).

    The logits are binned first (``bins`` bins), so the cost does not grow with the
    number of scores.
    """
    z = logit(scores).reshape(-1)
    at = np.asarray(grid, dtype=np.float64)
    if z.size == 0:
        return np.zeros_like(at)
    spread = float(np.std(z)) if z.size > 1 else 0.0
    h = max(spread * z.size ** (-0.2), 0.05)
    counts, edges = np.histogram(z, bins=bins, range=(z.min() - 1e-9, z.max() + 1e-9))
    centres = 0.5 * (edges[:-1] + edges[1:])
    keep = counts > 0
    centres, weights = centres[keep], counts[keep] / z.size
    zg = logit(at)
    kernel = np.exp(-0.5 * ((zg[:, None] - centres[None, :]) / h) ** 2)
    g = kernel @ weights / (h * math.sqrt(2.0 * math.pi))
    q = np.clip(at, EPS, 1.0 - EPS)
    return np.asarray(g / (q * (1.0 - q)), dtype=np.float64)
