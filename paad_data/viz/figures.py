"""The trainer's and evaluator's figures, as the PAAD reference and paper draw them: the
learning curve (train loss above, test average precision below), the precision-recall
curve and the score densities of normal and failure points.

Each ``*_figure`` function returns the matplotlib Figure (to restyle or show); the
function of the same name without ``_figure`` writes it to a file and returns the path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from paad_data.model.metrics import score_density
from paad_data.viz import plot

if TYPE_CHECKING:
    from matplotlib.figure import Figure

NORMAL_COLOUR = plot.BLUE
FAILURE_COLOUR = plot.VERMILION
DENSITY_GRID = np.linspace(0.001, 0.999, 999)
# The densities peak near 0 and 1; above this many times their highest value inside
# [0.05, 0.95] they are cut, as the paper cuts the upper parts of its pdfs.
_CLIP_FACTOR = 2.5


def learning_curve_figure(
    epochs: Sequence[int], train_loss: Sequence[float], eval_ap: Sequence[float], *,
    eval_f1: Sequence[float] | None = None, eval_name: str = "test",
    title: str = "Train loss and test average precision",
) -> Figure:
    """Train loss over the epochs above, the evaluation split's average precision (and F1
    at 0.5) below, the epoch of the best average precision marked (best.pt)."""
    x = np.asarray(epochs, dtype=np.float64)
    ap = np.asarray(eval_ap, dtype=np.float64)
    markers = "o" if len(x) <= 30 else None
    with plot.styled():
        from matplotlib.ticker import MaxNLocator

        fig = plot.new_figure(6.4, 4.8)
        top, bottom = fig.subplots(2, 1, sharex=True)
        top.plot(x, train_loss, color=plot.BLACK, marker=markers, markersize=3)
        top.set_ylabel("train loss")
        top.set_title(title if eval_name == "test" else title.replace("test", eval_name))
        bottom.plot(x, ap, color=plot.BLUE, marker=markers, markersize=3,
                    label=f"{eval_name} average precision (PR-AUC)")
        if eval_f1 is not None:
            bottom.plot(x, eval_f1, color=plot.GREEN, linestyle="--", linewidth=1.2,
                        marker="s" if markers else None, markersize=3,
                        label=f"{eval_name} F1 at 0.5")
        if np.isfinite(ap).any():
            best = int(np.nanargmax(ap))
            for ax in (top, bottom):
                ax.axvline(x[best], color=plot.GREY, linestyle=":", linewidth=1.0)
            bottom.plot([x[best]], [ap[best]], linestyle="none", marker="*", markersize=11,
                        color=plot.BLUE, label=f"best.pt: epoch {int(x[best])}, "
                                               f"AP {ap[best]:.3f}")
        bottom.set_ylim(0.0, 1.02)
        bottom.set_ylabel(f"{eval_name} metric")
        bottom.set_xlabel("epoch")
        fig.legend(loc="outside lower center", ncols=3)  # below: never over a curve
        bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
        lo, hi = (float(x.min()), float(x.max())) if len(x) else (1.0, 1.0)
        if hi - lo < 1:  # one epoch: a point in the middle, not a singular axis
            bottom.set_xlim(lo - 0.5, hi + 0.5)
            bottom.set_xticks(x)
        else:  # room for the markers at the ends
            pad = max(0.2, 0.02 * (hi - lo))
            bottom.set_xlim(lo - pad, hi + pad)
    return fig


def learning_curve(
    epochs: Sequence[int], train_loss: Sequence[float], eval_ap: Sequence[float], path: Path,
    *, eval_f1: Sequence[float] | None = None, eval_name: str = "test",
) -> Path:
    """Write ``learning_curve_figure`` to ``path`` (.png, .pdf or .svg)."""
    fig = learning_curve_figure(epochs, train_loss, eval_ap, eval_f1=eval_f1,
                                eval_name=eval_name)
    return plot.save_figure(fig, path)


def pr_curve_figure(
    curves: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]], *,
    prevalence: float | None = None, title: str = "Precision-recall",
) -> Figure:
    """Precision against recall, one step line per named ``(precision, recall)`` pair
    (recall increasing, as ``metrics.precision_recall_curve`` gives them); ``prevalence``,
    the share of failure steps, is the precision of a detector that guesses."""
    with plot.styled():
        fig = plot.new_figure(5.0, 5.2)
        ax = fig.subplots()
        for label, (precision, recall) in curves.items():
            ax.plot(recall, precision, drawstyle="steps-pre", label=label)
        if prevalence is not None and np.isfinite(prevalence):
            ax.axhline(prevalence, color=plot.GREY, linestyle="--", linewidth=1.0,
                       label=f"chance (failure share {prevalence:.3f})")
        ax.set_xlim(0.0, 1.0)
        ax.set_ylim(0.0, 1.02)
        ax.set_aspect("equal")
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.set_title(title)
        fig.legend(loc="outside lower center")
    return fig


def pr_curve(
    curves: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]], path: Path, *,
    prevalence: float | None = None, title: str = "Precision-recall",
) -> Path:
    """Write ``pr_curve_figure`` to ``path`` (.png, .pdf or .svg)."""
    return plot.save_figure(pr_curve_figure(curves, prevalence=prevalence, title=title), path)


def score_densities_figure(
    normal: npt.ArrayLike, failure: npt.ArrayLike, *, threshold: float = 0.5,
    title: str = "Predicted probability of failure",
) -> Figure:
    """The densities on [0, 1] of the predicted probabilities of normal and failure steps:
    a Gaussian kernel density of their logits carried back to [0, 1] (the paper's
    transformation trick, ``metrics.score_density``). Their peaks at 0 and 1 are cut when
    they would flatten the rest, as the paper's figure omits the upper parts."""
    scores = {"normal": np.asarray(normal, np.float64).reshape(-1),
              "failure": np.asarray(failure, np.float64).reshape(-1)}
    colours = {"normal": NORMAL_COLOUR, "failure": FAILURE_COLOUR}
    dens = {k: score_density(v, DENSITY_GRID) for k, v in scores.items()}
    inner = (DENSITY_GRID >= 0.05) & (DENSITY_GRID <= 0.95)
    peak = max(float(d.max()) for d in dens.values())
    cap = _CLIP_FACTOR * max(*(float(d[inner].max()) for d in dens.values()), 0.5)
    top = min(peak, cap) * 1.05 if peak > 0 else 1.0
    with plot.styled():
        fig = plot.new_figure(6.4, 3.6)
        ax = fig.subplots()
        for key, d in dens.items():
            n = len(scores[key])
            ax.fill_between(DENSITY_GRID, d, color=colours[key], alpha=0.25, linewidth=0)
            ax.plot(DENSITY_GRID, d, color=colours[key], label=f"{key} steps (n = {n})")
        ax.axvline(threshold, color=plot.GREY, linestyle=":", linewidth=1.0,
                   label=f"threshold {threshold:g}")
        ax.set_xlim(0.0, 1.0)
        ax.set_ylim(0.0, top)
        ax.set_xlabel("predicted probability of failure")
        ax.set_ylabel("density")
        ax.set_title(title)
        if peak > top:
            ax.text(0.5, 0.97, f"upper parts cut (peaks up to {peak:.3g})", ha="center",
                    va="top", transform=ax.transAxes, fontsize=8, color=plot.GREY,
                    bbox={"facecolor": "white", "edgecolor": "none", "pad": 1.0})
        fig.legend(loc="outside lower center", ncols=3)  # below: never over a curve
    return fig


def score_densities(
    normal: npt.ArrayLike, failure: npt.ArrayLike, path: Path, *, threshold: float = 0.5,
) -> Path:
    """Write ``score_densities_figure`` to ``path`` (.png, .pdf or .svg)."""
    return plot.save_figure(score_densities_figure(normal, failure, threshold=threshold), path)
