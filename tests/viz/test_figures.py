"""The matplotlib figures: drawn by matplotlib, written as PNG, PDF and SVG that parse,
with what a reader needs to see (limits, marks, legends)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from figure_files import FORMATS, check_figure_file

from paad_data.errors import UsageError
from paad_data.model.metrics import precision_recall_curve
from paad_data.viz import figures, plot, timeline

RNG = np.random.default_rng(0)
LABELS = RNG.random(4000) < 0.15
SCORES = 1 / (1 + np.exp(-(RNG.normal(0.0, 1.5, 4000) + np.where(LABELS, 2.0, -2.0))))


def _rows() -> list[timeline.TimelineRow]:
    ns = 1_000_000_000
    t = np.arange(0, 20 * ns, ns // 3, dtype=np.int64)
    auto = (t < 8 * ns) | (t >= 11 * ns)
    stamps = t[::2]
    return [
        timeline.TimelineRow("a.bag", 0, 20 * ns, timeline.mode_spans(t, auto, 20 * ns),
                             [(8 * ns, "disengagement")], stamps,
                             (stamps > 5 * ns) & (stamps < 8 * ns), note="re-read"),
        timeline.TimelineRow("b.bag", 0, 12 * ns, timeline.sampled_spans(stamps[:20], ns // 3),
                             [], stamps[:20], np.zeros(20, bool)),
    ]


def _draw_all(folder: Path, fmt: str) -> list[Path]:
    precision, recall, _ = precision_recall_curve(LABELS, SCORES)
    return [
        figures.learning_curve([1, 2, 3], [2.0, 1.4, 1.1], [0.4, 0.6, 0.7],
                               folder / f"lc.{fmt}", eval_f1=[0.3, 0.5, 0.6]),
        figures.pr_curve({"test": (precision, recall)}, folder / f"pr.{fmt}",
                         prevalence=float(LABELS.mean())),
        figures.score_densities(SCORES[~LABELS], SCORES[LABELS], folder / f"d.{fmt}"),
        timeline.save_timeline(_rows(), folder / f"tl.{fmt}", title="t"),
    ]


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_figure_is_written_in_every_format(tmp_path: Path, fmt: str) -> None:
    for path in _draw_all(tmp_path, fmt):
        assert path.suffix == f".{fmt}"
        check_figure_file(path)


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_same_figure_gives_the_same_bytes(tmp_path: Path, fmt: str) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = _draw_all(tmp_path / "a", fmt)
    b = _draw_all(tmp_path / "b", fmt)
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]


def test_figures_are_matplotlib_figures() -> None:
    from matplotlib.figure import Figure

    precision, recall, _ = precision_recall_curve(LABELS, SCORES)
    made = [
        figures.learning_curve_figure([1, 2], [1.0, 0.5], [0.5, 0.7]),
        figures.pr_curve_figure({"test": (precision, recall)}),
        figures.score_densities_figure(SCORES[~LABELS], SCORES[LABELS]),
        timeline.timeline_figure(_rows()),
    ]
    assert all(isinstance(f, Figure) for f in made)


def test_the_learning_curve_shows_loss_above_and_average_precision_below() -> None:
    fig = figures.learning_curve_figure([1, 2, 3, 4], [2.0, 1.5, 1.2, 1.3], [0.4, 0.7, 0.6, 0.65],
                                        eval_f1=[0.3, 0.5, 0.5, 0.5])
    top, bottom = fig.axes
    assert top.get_ylabel() == "train loss" and "average precision" in top.get_title()
    assert bottom.get_ylim() == (0.0, 1.02)
    assert list(top.lines[0].get_ydata()) == [2.0, 1.5, 1.2, 1.3]
    best = [line for line in bottom.lines if line.get_marker() == "*"]
    assert best and list(best[0].get_xdata()) == [2.0]  # best.pt: the highest AP
    assert "best.pt: epoch 2" in [t.get_text() for t in fig.legends[0].get_texts()][-1]


def test_one_epoch_draws_a_point_not_a_singular_axis() -> None:
    fig = figures.learning_curve_figure([1], [2.0], [0.4])
    assert fig.axes[1].get_xlim() == (0.5, 1.5)


def test_the_pr_curve_is_a_step_line_on_the_unit_square() -> None:
    precision, recall, _ = precision_recall_curve(LABELS, SCORES)
    fig = figures.pr_curve_figure({"test": (precision, recall)}, prevalence=0.15)
    ax = fig.axes[0]
    assert ax.get_xlim() == (0.0, 1.0) and ax.get_ylim() == (0.0, 1.02)
    assert ax.lines[0].get_drawstyle() == "steps-pre"
    assert list(ax.lines[1].get_ydata()) == [0.15, 0.15]  # chance


def test_densities_live_on_the_unit_interval_and_cut_their_peaks() -> None:
    fig = figures.score_densities_figure(SCORES[~LABELS], SCORES[LABELS])
    ax = fig.axes[0]
    normal, failure = ax.lines[0], ax.lines[1]
    assert ax.get_xlim() == (0.0, 1.0)
    x = normal.get_xdata()
    assert x.min() > 0.0 and x.max() < 1.0
    # Each density integrates to about 1 over [0, 1] (the logit transformation's Jacobian).
    for line in (normal, failure):
        assert np.trapezoid(line.get_ydata(), x) == pytest.approx(1.0, abs=0.05)
    # Normal points sit low, failure points high.
    assert x[np.argmax(normal.get_ydata())] < 0.3 < 0.7 < x[np.argmax(failure.get_ydata())]
    peaky = 1 / (1 + np.exp(-(RNG.normal(0.0, 3.0, 4000) + np.where(LABELS, 7.0, -7.0))))
    cut = figures.score_densities_figure(peaky[~LABELS], peaky[LABELS]).axes[0]
    assert cut.get_ylim()[1] < max(line.get_ydata().max() for line in cut.lines[:2])
    assert any("upper parts cut" in t.get_text() for t in cut.texts)


def test_style_is_editable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(plot.STYLE, "lines.linewidth", 4.0)
    fig = figures.learning_curve_figure([1, 2], [1.0, 0.5], [0.5, 0.7])
    assert fig.axes[0].lines[0].get_linewidth() == 4.0


def test_an_unknown_format_or_folder_is_a_usage_error(tmp_path: Path) -> None:
    fig = figures.learning_curve_figure([1, 2], [1.0, 0.5], [0.5, 0.7])
    with pytest.raises(UsageError, match="cannot write"):
        plot.save_figure(fig, tmp_path / "missing" / "x.png")
    with pytest.raises(UsageError, match=r"\.png, \.pdf, \.svg"):
        plot.save_figure(fig, tmp_path / "x.jpg")
    assert plot.with_format(tmp_path / "pr_curve.png", "svg").name == "pr_curve.svg"


def test_import_paad_data_loads_neither_matplotlib_nor_torch() -> None:
    code = ("import sys, paad_data, paad_data.viz.figures, paad_data.viz.timeline, "
            "paad_data.replay.figure; "
            "print(sorted(m for m in ('matplotlib', 'torch') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"
