"""The timeline picture of one replayed recording: the model's score against the threshold,
its alarms, the baseline's alarms, the disengagements, and the manual periods shaded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from paad_data.replay.report import LIDAR, MODEL, RecordingResult, ReplaySettings
from paad_data.viz.plot import LinePlot
from paad_data.viz.timeline import mode_spans

_NS = 1_000_000_000
# BGR, as cv2 draws (the Okabe-Ito colours of viz.plot's palette).
_MANUAL = (0, 159, 230)  # orange
_SCORE = (178, 114, 0)  # blue
_THRESHOLD = (110, 110, 110)
_ALARM = (0, 0, 0)
_LIDAR_ALARM = (167, 121, 204)  # reddish purple
_DISENGAGE = (0, 0, 213)  # red
_Y_TOP = 1.6  # headroom above the scores (at most 1) for the legend


def _verticals(times_s: npt.NDArray[np.float64], lo: float, hi: float
               ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """One vertical segment per time, NaN-separated (NaN breaks a LinePlot line)."""
    x = np.repeat(times_s, 3)
    y = np.tile([lo, hi, np.nan], len(times_s))
    x[2::3] = np.nan
    return x, y


def timeline_plot(result: RecordingResult, settings: ReplaySettings) -> LinePlot:
    """The plot; ``.save(path)`` writes the PNG."""
    t = result.trace
    model = result.detections[MODEL]
    m = model.matching
    title = (f"{t.name}: {m.n_detected}/{m.n_disengagements} disengagements detected, "
             f"{m.n_false} false detections")
    if LIDAR in result.detections:
        b = result.detections[LIDAR].matching
        title += f" (LiDAR baseline {b.n_detected}/{b.n_disengagements}, {b.n_false} false)"
    duration_s = max((t.end_ns - t.start_ns) / _NS, 1e-3)
    plot = LinePlot(title, "seconds from the recording's start", "anomaly score",
                    size=(1280, 480), xlim=(0.0, duration_s), ylim=(0.0, _Y_TOP))

    def rel(times_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        return (np.asarray(times_ns, dtype=np.int64) - t.start_ns) / _NS

    spans = [s for s in mode_spans(t.mode_ns, t.mode_auto, t.end_ns) if s.kind == "manual"]
    if spans:
        edges = np.array([[s.start_ns, s.start_ns, s.end_ns, s.end_ns] for s in spans])
        x = np.concatenate([np.append(rel(e), np.nan) for e in edges])
        y = np.tile([0.0, _Y_TOP, _Y_TOP, 0.0, np.nan], len(spans))
        plot.line(x, y, "manual", colour=_MANUAL, thickness=1, fill=True)
    plot.line(rel(t.tick_ns), model.scores, "PAAD score", colour=_SCORE)
    plot.line([0.0, duration_s], [settings.threshold] * 2, f"threshold {settings.threshold:g}",
              colour=_THRESHOLD, thickness=1)
    if LIDAR in result.detections:
        lidar = result.detections[LIDAR]
        plot.line(*_verticals(rel(t.tick_ns[lidar.alarms]), 0.0, 0.45), "LiDAR baseline alarm",
                  colour=_LIDAR_ALARM, thickness=2)
    plot.line(*_verticals(rel(t.tick_ns[model.alarms]), 0.0, 1.0), "PAAD alarm",
              colour=_ALARM, thickness=1)
    plot.line(*_verticals(rel(t.disengagements_ns), 0.0, _Y_TOP), "disengagement",
              colour=_DISENGAGE, thickness=3)
    return plot


def save_timeline(path: Path, result: RecordingResult, settings: ReplaySettings) -> Path:
    return timeline_plot(result, settings).save(path)
