"""The timeline figure of one replayed recording: the model's score against the threshold,
the manual periods shaded, and below it a strip of events: the disengagements (filled when
an alarm caught them, hollow when missed), the model's alarms (crosses when false) and the
LiDAR baseline's."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from paad_data.replay.report import LIDAR, MODEL, RecordingResult, ReplaySettings
from paad_data.viz import plot
from paad_data.viz.timeline import mode_spans

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from paad_data.replay.alarms import Matching

_NS = 1_000_000_000
MANUAL_COLOUR = plot.ORANGE
SCORE_COLOUR = plot.BLUE
DISENGAGE_COLOUR = plot.VERMILION
ALARM_COLOUR = plot.BLACK
LIDAR_COLOUR = plot.PURPLE
# Rows of the event strip, top to bottom.
EVENT_ROWS = {"disengagement": 2.0, MODEL: 1.0, LIDAR: 0.0}


def timeline_figure(result: RecordingResult, settings: ReplaySettings) -> Figure:
    """The figure of ``result`` (score on [0, 1] above, events below, shared time axis)."""
    t = result.trace
    model = result.detections[MODEL]
    m = model.matching
    title = (f"{t.name}: {m.n_detected} of {m.n_disengagements} disengagements detected, "
             f"{m.n_false} false detection{'' if m.n_false == 1 else 's'}")
    if LIDAR in result.detections:
        b = result.detections[LIDAR].matching
        title += f" (LiDAR baseline: {b.n_detected} of {b.n_disengagements}, {b.n_false} false)"
    duration_s = max((t.end_ns - t.start_ns) / _NS, 1e-3)

    def rel(times_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        return (np.asarray(times_ns, dtype=np.int64) - t.start_ns) / _NS

    with plot.styled():
        fig = plot.new_figure(12.0, 4.2)
        score_ax, events = fig.subplots(2, 1, sharex=True, height_ratios=(3.0, 1.0))
        for i, span in enumerate(s for s in mode_spans(t.mode_ns, t.mode_auto, t.end_ns)
                                 if s.kind == "manual"):
            for ax in (score_ax, events):
                ax.axvspan((span.start_ns - t.start_ns) / _NS, (span.end_ns - t.start_ns) / _NS,
                           color=MANUAL_COLOUR, alpha=0.22, linewidth=0,
                           label="manual" if i == 0 and ax is score_ax else None)
        score_ax.plot(rel(t.tick_ns), model.scores, color=SCORE_COLOUR, linewidth=1.2,
                      label=f"PAAD score (gamma {settings.gamma:g})")
        score_ax.axhline(settings.threshold, color=plot.GREY, linestyle="--", linewidth=1.0,
                         label=f"threshold {settings.threshold:g}")
        for d in rel(t.disengagements_ns):
            score_ax.axvline(d, color=DISENGAGE_COLOUR, linewidth=1.0, alpha=0.8)
        score_ax.set_ylim(-0.02, 1.03)  # the score is bounded by 1: no more headroom
        score_ax.set_yticks([0.0, 0.25, 0.5, 0.75, 1.0])
        score_ax.set_ylabel("anomaly score")
        score_ax.set_title(title, loc="left")
        score_ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
        _events(events, rel(t.disengagements_ns), m, rel(t.tick_ns[model.alarms]), result)
        events.set_xlim(0.0, duration_s)
        events.set_xlabel("seconds from the recording's start")
    return fig


def _events(ax: Axes, disengagements_s: npt.NDArray[np.float64], m: Matching,
            alarms_s: npt.NDArray[np.float64], result: RecordingResult) -> None:
    """The event strip: one row per kind of event."""
    y = EVENT_ROWS
    caught = m.detected.astype(bool)
    ax.plot(disengagements_s[caught], np.full(int(caught.sum()), y["disengagement"]),
            linestyle="none", marker="v", markersize=8, color=DISENGAGE_COLOUR,
            label=_listed("disengagement, detected", caught.sum()))
    ax.plot(disengagements_s[~caught], np.full(int((~caught).sum()), y["disengagement"]),
            linestyle="none", marker="v", markersize=8, markerfacecolor="white",
            color=DISENGAGE_COLOUR, label=_listed("disengagement, missed", (~caught).sum()))
    false = m.false_alarm.astype(bool)
    ax.plot(alarms_s[~false], np.full(int((~false).sum()), y[MODEL]), linestyle="none",
            marker="|", markersize=10, markeredgewidth=1.5, color=ALARM_COLOUR,
            label=_listed("PAAD alarm", (~false).sum()))
    ax.plot(alarms_s[false], np.full(int(false.sum()), y[MODEL]), linestyle="none",
            marker="x", markersize=6, color=ALARM_COLOUR,
            label=_listed("PAAD alarm, false", false.sum()))
    rows = ["disengagement", MODEL]
    if LIDAR in result.detections:
        lidar = result.detections[LIDAR]
        at = (result.trace.tick_ns[lidar.alarms] - result.trace.start_ns) / _NS
        lf = lidar.matching.false_alarm.astype(bool)
        ax.plot(at[~lf], np.full(int((~lf).sum()), y[LIDAR]), linestyle="none", marker="|",
                markersize=10, markeredgewidth=1.5, color=LIDAR_COLOUR,
                label=_listed("LiDAR baseline alarm", (~lf).sum()))
        ax.plot(at[lf], np.full(int(lf.sum()), y[LIDAR]), linestyle="none", marker="x",
                markersize=6, color=LIDAR_COLOUR,
                label=_listed("LiDAR baseline alarm, false", lf.sum()))
        rows.append(LIDAR)
    labels = {"disengagement": "disengagements", MODEL: "PAAD alarms",
              LIDAR: "LiDAR alarms"}
    ax.set_yticks([y[r] for r in rows], [labels[r] for r in rows])
    ax.set_ylim(min(y[r] for r in rows) - 0.6, y["disengagement"] + 0.6)
    ax.grid(axis="y", visible=False)
    ax.tick_params(axis="y", length=0)
    if ax.get_legend_handles_labels()[0]:  # none where nothing happened
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.25))


def _listed(label: str, n: int | np.integer[Any]) -> str:
    """``label`` for the legend where ``n`` events are drawn; none for no events."""
    return label if int(n) > 0 else "_nolegend_"


def save_timeline(path: Path, result: RecordingResult, settings: ReplaySettings) -> Path:
    """Write ``timeline_figure`` to ``path`` (.png, .pdf or .svg)."""
    return plot.save_figure(timeline_figure(result, settings), path)
