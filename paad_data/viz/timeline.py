"""A timeline picture: per recording, its autonomous and manual periods, its disengagements,
and the datapoints kept (normal and anomalous). Reusable for replay (detections as marks).

The periods come in as arrays (``mode_spans``, ``sampled_spans`` and
``estimated_disengagements`` are pure); the figure is drawn with matplotlib.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from paad_data.viz import plot

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.figure import Figure

_NS = 1_000_000_000

# Kinds of spans and marks, and how each is drawn.
COLOURS: dict[str, str] = {
    "autonomous": plot.GREEN,
    "manual": plot.ORANGE,
    "unknown": "#D0D0D0",
    "sampled": plot.SKY,
    "disengagement": plot.VERMILION,
    "normal": plot.BLUE,
    "anomalous": plot.VERMILION,
}
BAR_H = 0.36  # bar height, in rows


@dataclass(frozen=True)
class Span:
    start_ns: int
    end_ns: int
    kind: str


@dataclass(frozen=True)
class TimelineRow:
    """One recording: its extent, spans (drive mode), marks (events) and sample ticks."""

    name: str
    start_ns: int
    end_ns: int
    spans: list[Span] = field(default_factory=list)
    marks: list[tuple[int, str]] = field(default_factory=list)
    samples_ns: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    anomalous: npt.NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    note: str = ""


def mode_spans(times_ns: npt.ArrayLike, autonomous: npt.ArrayLike, end_ns: int) -> list[Span]:
    """Autonomous/manual spans from drive-mode messages (each holds until the next)."""
    times = np.asarray(times_ns, dtype=np.int64)
    auto = np.asarray(autonomous, dtype=bool)
    spans: list[Span] = []
    if not len(times):
        return spans
    change = np.flatnonzero(np.diff(auto.astype(np.int8))) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(times)]])
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        stop = int(times[b]) if b < len(times) else max(int(end_ns), int(times[-1]))
        spans.append(Span(int(times[a]), stop, "autonomous" if auto[a] else "manual"))
    return spans


def sampled_spans(stamps_ns: npt.ArrayLike, period_ns: int) -> list[Span]:
    """Runs of consecutive datapoints (gaps over 1.5 periods split a run): where a shard
    shows the robot autonomous, when its drive mode is not known otherwise."""
    stamps = np.sort(np.asarray(stamps_ns, dtype=np.int64))
    if not len(stamps):
        return []
    breaks = np.flatnonzero(np.diff(stamps) > period_ns * 3 // 2) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [len(stamps)]]) - 1
    return [Span(int(stamps[a]), int(stamps[b]) + period_ns, "sampled")
            for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]


def estimated_disengagements(stamps_ns: npt.ArrayLike, labels: npt.ArrayLike,
                             period_ns: int) -> list[int]:
    """Disengagement times implied by labels alone: a run of datapoints that ends on an
    anomalous one ended at a failure, ``first_failure_step`` periods after its last tick."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    label = np.asarray(labels).astype(bool)
    out = []
    for span in sampled_spans(stamps, period_ns):
        last = int(np.flatnonzero(stamps < span.end_ns)[-1])
        if label[last].any():
            out.append(int(stamps[last]) + int(label[last].argmax()) * period_ns)
    return out


def timeline_figure(rows: Sequence[TimelineRow], *, title: str = "") -> Figure:
    """One bar per recording on a shared time axis (seconds from each recording's start):
    its drive-mode spans, its disengagements (red marks) and, under the bar, a tick per
    datapoint kept (red and longer: anomalous)."""
    import matplotlib.patches as mpatches
    from matplotlib.lines import Line2D

    longest = max((r.end_ns - r.start_ns for r in rows), default=_NS) / _NS
    span_s = max(longest, 1.0)
    with plot.styled():
        fig = plot.new_figure(11.0, 1.3 + 0.62 * max(len(rows), 1))
        ax = fig.subplots()
        for k, row in enumerate(rows):
            y = -float(k)  # first recording on top

            def rel(t_ns: int, row: TimelineRow = row) -> float:
                return (t_ns - row.start_ns) / _NS

            ax.broken_barh([(0.0, rel(row.end_ns))], (y - BAR_H / 2, BAR_H),
                           facecolors=COLOURS["unknown"], linewidth=0)
            for kind in ("autonomous", "manual", "sampled"):
                spans = [(rel(s.start_ns), rel(s.end_ns) - rel(s.start_ns))
                         for s in row.spans if s.kind == kind]
                if spans:
                    ax.broken_barh(spans, (y - BAR_H / 2, BAR_H), facecolors=COLOURS[kind],
                                   linewidth=0)
            t = (row.samples_ns - row.start_ns) / _NS
            bad = row.anomalous.astype(bool)
            base = y - BAR_H / 2 - 0.04
            ax.vlines(t[~bad], base - 0.08, base, colors=COLOURS["normal"], linewidth=0.5)
            ax.vlines(t[bad], base - 0.16, base, colors=COLOURS["anomalous"], linewidth=0.6)
            marks = [rel(t_ns) for t_ns, _ in row.marks]
            ax.vlines(marks, y - BAR_H / 2, y + BAR_H / 2 + 0.06,
                      colors=COLOURS["disengagement"], linewidth=1.6)
            ax.plot(marks, [y + BAR_H / 2 + 0.12] * len(marks), linestyle="none", marker="v",
                    markersize=6, color=COLOURS["disengagement"])
        notes = {r.note for r in rows}
        shared = notes.pop() if len(notes) == 1 else ""  # said once, in the title
        plot.style_lanes(ax, [_row_label(r, shared) for r in rows], span_s, pad=0.45,
                         fontsize=8)
        if title or shared:
            ax.set_title(f"{title} ({shared})" if title and shared else title or shared,
                         loc="left")
        handles: list[Artist] = [mpatches.Patch(color=COLOURS[k], label=text) for k, text in (
            ("autonomous", "autonomous"), ("manual", "manual"), ("unknown", "not known"),
            ("sampled", "run of datapoints (mode not known)"))]
        handles += [
            Line2D([], [], color=COLOURS["disengagement"], marker="v", linewidth=1.6,
                   label="disengagement"),
            Line2D([], [], color=COLOURS["normal"], linewidth=1.0, label="datapoint"),
            Line2D([], [], color=COLOURS["anomalous"], linewidth=1.0,
                   label="anomalous datapoint"),
        ]
        fig.legend(handles=handles, loc="outside lower center", ncols=len(handles))
    return fig


def save_timeline(rows: Sequence[TimelineRow], path: Path, *, title: str = "") -> Path:
    """Write ``timeline_figure`` to ``path`` (.png, .pdf or .svg)."""
    return plot.save_figure(timeline_figure(rows, title=title), path)


def _row_label(row: TimelineRow, shared_note: str = "") -> str:
    name = row.name if len(row.name) <= 32 else row.name[:29] + "..."
    return f"{name}\n{row.note}" if row.note and row.note != shared_note else name
