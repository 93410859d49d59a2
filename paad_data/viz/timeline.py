"""A timeline picture: per recording, its autonomous and manual periods, its disengagements,
and the datapoints kept (normal and anomalous). Reusable for replay (detections as marks).

Pure: the periods come in as arrays, the picture goes out as an RGB array.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from paad_data.viz.plot import nice_ticks

U8 = npt.NDArray[np.uint8]
RGB = tuple[int, int, int]
_NS = 1_000_000_000

# Kinds of spans and marks, and how each is drawn (RGB).
COLOURS: dict[str, RGB] = {
    "autonomous": (90, 180, 90),
    "manual": (240, 150, 40),
    "unknown": (205, 205, 205),
    "sampled": (160, 190, 235),
    "disengagement": (210, 20, 20),
    "normal": (120, 160, 220),
    "anomalous": (210, 20, 20),
}
NAME_PX = 230
ROW_PX = 46
BAR_PX = 16
_INK: RGB = (40, 40, 40)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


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


def render_timeline(rows: Sequence[TimelineRow], *, width: int = 1100, title: str = "") -> U8:
    """One row per recording on a shared time axis (seconds from each recording's start)."""
    top = 34 if title else 12
    height = top + ROW_PX * max(len(rows), 1) + 64
    img = np.full((height, width, 3), 255, dtype=np.uint8)
    x0, x1 = NAME_PX, width - 20
    longest = max((r.end_ns - r.start_ns for r in rows), default=_NS) / _NS
    span_s = max(longest, 1.0)

    def px(t_ns: int, row: TimelineRow) -> int:
        return round(x0 + (t_ns - row.start_ns) / _NS / span_s * (x1 - x0))

    axis_y = top + ROW_PX * len(rows) + 4
    for tick in nice_ticks(0.0, span_s, 8):
        u = round(x0 + tick / span_s * (x1 - x0))
        cv2.line(img, (u, top), (u, axis_y), (232, 232, 232), 1)
        cv2.putText(img, f"{tick:g}", (u - 8, axis_y + 16), _FONT, 0.4, _INK, 1, cv2.LINE_AA)
    cv2.putText(img, "seconds from the recording's start", (x0, axis_y + 34), _FONT, 0.42,
                _INK, 1, cv2.LINE_AA)
    for k, row in enumerate(rows):
        y = top + k * ROW_PX
        _draw_row(img, row, y, px)
    _legend(img, height - 14)
    if title:
        cv2.putText(img, title, (10, 22), _FONT, 0.55, _INK, 1, cv2.LINE_AA)
    return img


def _draw_row(img: U8, row: TimelineRow, y: int, to_px: Callable[[int, TimelineRow], int]
              ) -> None:
    name = row.name if len(row.name) <= 30 else row.name[:27] + "..."
    cv2.putText(img, name, (8, y + 14), _FONT, 0.42, _INK, 1, cv2.LINE_AA)
    if row.note:
        cv2.putText(img, row.note, (8, y + 30), _FONT, 0.36, (110, 110, 110), 1, cv2.LINE_AA)
    bar = (y + 2, y + 2 + BAR_PX)
    cv2.rectangle(img, (to_px(row.start_ns, row), bar[0]), (to_px(row.end_ns, row), bar[1]),
                  COLOURS["unknown"], -1)
    for span in row.spans:
        a = to_px(span.start_ns, row)
        b = max(to_px(span.end_ns, row) - 1, a)
        cv2.rectangle(img, (a, bar[0]), (b, bar[1]), COLOURS.get(span.kind, COLOURS["unknown"]), -1)
    tick_y = y + 6 + BAR_PX
    for t, bad in zip(row.samples_ns.tolist(), row.anomalous.tolist(), strict=True):
        u = to_px(int(t), row)
        colour = COLOURS["anomalous" if bad else "normal"]
        cv2.line(img, (u, tick_y), (u, tick_y + (10 if bad else 6)), colour, 1)
    for t, kind in row.marks:
        u = to_px(t, row)
        colour = COLOURS.get(kind, _INK)
        cv2.line(img, (u, y), (u, y + BAR_PX + 4), colour, 2)
        tri = np.array([[u, y + 1], [u - 5, y - 7], [u + 5, y - 7]], dtype=np.int32)
        cv2.fillPoly(img, [tri], colour, cv2.LINE_AA)


def _legend(img: U8, y: int) -> None:
    x = 10
    items = [("autonomous", "autonomous"), ("manual", "manual"), ("unknown", "not known"),
             ("sampled", "run of datapoints (mode not known)"),
             ("disengagement", "disengagement"), ("normal", "datapoint"),
             ("anomalous", "anomalous datapoint")]
    for kind, text in items:
        cv2.rectangle(img, (x, y - 9), (x + 14, y + 1), COLOURS[kind], -1)
        cv2.putText(img, text, (x + 19, y), _FONT, 0.4, _INK, 1, cv2.LINE_AA)
        x += 28 + cv2.getTextSize(text, _FONT, 0.4, 1)[0][0]
