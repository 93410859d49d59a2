"""The trainer's and evaluator's pictures, drawn with ``LinePlot``: the learning curve,
the precision-recall curve and the score densities of normal and failure points."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from paad_data.viz.plot import PALETTE, LinePlot

NORMAL_COLOUR = PALETTE[0]
FAILURE_COLOUR = PALETTE[1]


def learning_curve(
    epochs: Sequence[float], series: Mapping[str, Sequence[float]], path: Path,
    title: str = "Learning curve",
) -> Path:
    """One line per named series (train BCE, eval PR-AUC, F1, ...) over the epochs."""
    plot = LinePlot(title, "epoch", "value")
    values = [v for s in series.values() for v in s if np.isfinite(v)]
    plot.ylim = (0.0, max([1.0, *values]))
    if len(epochs) == 1:
        plot.xlim = (epochs[0] - 0.5, epochs[0] + 0.5)
    for label, ys in series.items():
        plot.line(epochs, ys, label)
    return plot.save(path)


def pr_curve(
    curves: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]], path: Path,
    title: str = "Precision-recall",
) -> Path:
    """Precision against recall, one line per named ``(precision, recall)`` pair."""
    plot = LinePlot(title, "recall", "precision", xlim=(0.0, 1.0), ylim=(0.0, 1.02))
    for label, (precision, recall) in curves.items():
        plot.line(recall, precision, label)
    return plot.save(path)


def score_densities(
    grid: npt.ArrayLike, normal: npt.ArrayLike, failure: npt.ArrayLike, path: Path,
    title: str = "Score density",
) -> Path:
    """The densities of predicted scores of normal and failure points, shaded."""
    plot = LinePlot(title, "predicted probability of failure", "density", xlim=(0.0, 1.0))
    peak = float(np.nanmax(np.r_[np.asarray(normal, float), np.asarray(failure, float), 1.0]))
    plot.ylim = (0.0, peak * 1.05)
    plot.line(grid, normal, "normal", colour=NORMAL_COLOUR, fill=True)
    plot.line(grid, failure, "failure", colour=FAILURE_COLOUR, fill=True)
    return plot.save(path)
