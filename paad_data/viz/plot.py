"""A small line and curve plotter drawing PNGs with cv2 and numpy (matplotlib is not a
dependency): axes with 'nice' ticks, grid, labels, a title, a legend, filled curves.

    LinePlot("PR curve", "recall", "precision", xlim=(0, 1), ylim=(0, 1))
        .line(recall, precision, "overall").save(path)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from paad_data.errors import UsageError

Colour = tuple[int, int, int]  # BGR, as cv2 draws
# A colour-blind-safe cycle (Okabe-Ito), in BGR.
PALETTE: tuple[Colour, ...] = (
    (178, 114, 0), (0, 94, 213), (115, 158, 0), (167, 121, 204), (0, 159, 230),
    (233, 180, 86), (66, 228, 240), (0, 0, 0),
)
_ToPixels = Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64]], npt.NDArray[np.int32]]
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_INK: Colour = (40, 40, 40)
_GRID: Colour = (225, 225, 225)


def nice_ticks(lo: float, hi: float, max_ticks: int = 6) -> list[float]:
    """Round tick values (steps of 1, 2 or 5 times a power of ten) covering [lo, hi]:
    at most about ``max_ticks`` of them, and at least two."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(max_ticks - 1, 1)
    power = 10.0 ** math.floor(math.log10(raw))
    steps = [m * power for m in (0.2, 0.5, 1.0, 2.0, 5.0, 10.0)]
    first = next(i for i, step in enumerate(steps) if step >= raw * (1 - 1e-9))
    for step in reversed(steps[: first + 1]):
        ticks = _ticks(lo, hi, step)
        if len(ticks) >= 2:
            return ticks
    return [lo, hi]


def _ticks(lo: float, hi: float, step: float) -> list[float]:
    start = math.ceil(lo / step - 1e-9)
    stop = math.floor(hi / step + 1e-9)
    return [round(i * step, 12) + 0.0 for i in range(start, stop + 1)]


def _label(value: float) -> str:
    text = f"{value:.6g}"
    return "0" if text in {"-0", "0"} else text


@dataclass
class _Series:
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    label: str
    colour: Colour
    thickness: int
    fill: bool


@dataclass
class LinePlot:
    """A plot of line series over shared axes; limits default to the data's range."""

    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    size: tuple[int, int] = (640, 420)  # width, height in pixels
    xlim: tuple[float, float] | None = None
    ylim: tuple[float, float] | None = None
    series: list[_Series] = field(default_factory=list)

    def line(
        self,
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        label: str = "",
        *,
        colour: Colour | None = None,
        thickness: int = 2,
        fill: bool = False,
    ) -> LinePlot:
        """Add a series (NaN points break the line); ``fill`` shades the area under it."""
        xs = np.asarray(x, dtype=np.float64).reshape(-1)
        ys = np.asarray(y, dtype=np.float64).reshape(-1)
        if xs.shape != ys.shape:
            raise ValueError(f"series {label!r}: {xs.size} x values but {ys.size} y values")
        chosen = colour or PALETTE[len(self.series) % len(PALETTE)]
        self.series.append(_Series(xs, ys, label, chosen, thickness, fill))
        return self

    def _limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        def span(values: list[npt.NDArray[np.float64]], given: tuple[float, float] | None,
                 ) -> tuple[float, float]:
            if given is not None:
                return given
            finite = np.concatenate([v[np.isfinite(v)] for v in values] or [np.zeros(0)])
            if not finite.size:
                return (0.0, 1.0)
            lo, hi = float(finite.min()), float(finite.max())
            if hi - lo < 1e-12:
                lo, hi = lo - 0.5, hi + 0.5
            return lo, hi

        return (span([s.x for s in self.series], self.xlim),
                span([s.y for s in self.series], self.ylim))

    def render(self) -> npt.NDArray[np.uint8]:
        """The plot as a BGR image (height, width, 3)."""
        width, height = self.size
        img = np.full((height, width, 3), 255, dtype=np.uint8)
        left, right, top, bottom = 72, width - 18, 36 if self.title else 16, height - 52
        (x0, x1), (y0, y1) = self._limits()

        def px(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> npt.NDArray[np.int32]:
            u = left + (x - x0) / (x1 - x0) * (right - left)
            v = bottom - (y - y0) / (y1 - y0) * (bottom - top)
            return np.stack([u, v], axis=-1).clip(-1e4, 1e4).round().astype(np.int32)

        for tick in nice_ticks(x0, x1):
            u = int(px(np.array([tick]), np.array([y0]))[0, 0])
            cv2.line(img, (u, top), (u, bottom), _GRID, 1)
            cv2.line(img, (u, bottom), (u, bottom + 5), _INK, 1)
            self._text(img, _label(tick), (u, bottom + 20), 0.42, centre=True)
        for tick in nice_ticks(y0, y1):
            v = int(px(np.array([x0]), np.array([tick]))[0, 1])
            cv2.line(img, (left, v), (right, v), _GRID, 1)
            cv2.line(img, (left - 5, v), (left, v), _INK, 1)
            size = cv2.getTextSize(_label(tick), _FONT, 0.42, 1)[0]
            self._text(img, _label(tick), (left - 8 - size[0], v + size[1] // 2), 0.42)
        canvas = img.copy()  # series are clipped to the plot area
        for s in self.series:
            self._draw_series(canvas, s, px, bottom)
        img[top : bottom + 1, left : right + 1] = canvas[top : bottom + 1, left : right + 1]
        cv2.rectangle(img, (left, top), (right, bottom), _INK, 1)
        if self.title:
            self._text(img, self.title, ((left + right) // 2, 24), 0.55, centre=True)
        self._text(img, self.xlabel, ((left + right) // 2, height - 12), 0.48, centre=True)
        self._ylabel(img, (top + bottom) // 2)
        self._legend(img, right, top)
        return img

    def _draw_series(self, canvas: npt.NDArray[np.uint8], s: _Series, px: _ToPixels,
                     bottom: int) -> None:
        ok = np.isfinite(s.x) & np.isfinite(s.y)
        runs = np.split(np.arange(s.x.size), np.flatnonzero(np.diff(ok.astype(np.int8))) + 1)
        for run in runs:
            if not run.size or not ok[run[0]]:
                continue
            pts = px(s.x[run], s.y[run])
            if s.fill and len(pts) > 1:
                poly = np.concatenate([pts, [[pts[-1, 0], bottom], [pts[0, 0], bottom]]])
                shade = tuple(int(255 - (255 - c) * 0.25) for c in s.colour)
                cv2.fillPoly(canvas, [poly.reshape(-1, 1, 2)], shade)
            cv2.polylines(canvas, [pts.reshape(-1, 1, 2)], False, s.colour, s.thickness,
                          cv2.LINE_AA)

    def _text(self, img: npt.NDArray[np.uint8], text: str, at: tuple[int, int], scale: float,
              centre: bool = False) -> None:
        if not text:
            return
        u, v = at
        if centre:
            u -= cv2.getTextSize(text, _FONT, scale, 1)[0][0] // 2
        cv2.putText(img, text, (u, v), _FONT, scale, _INK, 1, cv2.LINE_AA)

    def _ylabel(self, img: npt.NDArray[np.uint8], centre_v: int) -> None:
        if not self.ylabel:
            return
        (w, h), base = cv2.getTextSize(self.ylabel, _FONT, 0.48, 1)
        strip = np.full((h + base + 4, w + 4, 3), 255, dtype=np.uint8)
        cv2.putText(strip, self.ylabel, (2, h + 2), _FONT, 0.48, _INK, 1, cv2.LINE_AA)
        rotated = np.ascontiguousarray(np.rot90(strip))
        rh, rw = rotated.shape[:2]
        v0 = max(centre_v - rh // 2, 0)
        rh = min(rh, img.shape[0] - v0)
        img[v0 : v0 + rh, 4 : 4 + rw] = np.minimum(img[v0 : v0 + rh, 4 : 4 + rw], rotated[:rh])

    def _legend(self, img: npt.NDArray[np.uint8], right: int, top: int) -> None:
        labelled = [s for s in self.series if s.label]
        if not labelled:
            return
        widths = [cv2.getTextSize(s.label, _FONT, 0.42, 1)[0][0] for s in labelled]
        box_w, row_h = max(widths) + 44, 18
        u0, v0 = right - box_w - 8, top + 8
        cv2.rectangle(img, (u0, v0), (u0 + box_w, v0 + row_h * len(labelled) + 6),
                      (255, 255, 255), -1)
        cv2.rectangle(img, (u0, v0), (u0 + box_w, v0 + row_h * len(labelled) + 6), _GRID, 1)
        for i, s in enumerate(labelled):
            v = v0 + 14 + i * row_h
            cv2.line(img, (u0 + 6, v - 4), (u0 + 30, v - 4), s.colour, 2, cv2.LINE_AA)
            self._text(img, s.label, (u0 + 36, v), 0.42)

    def save(self, path: Path) -> Path:
        """Write the plot as a PNG (through a temporary name, so no half-written file)."""
        tmp = path.with_name(f".tmp-{path.name}")
        if not cv2.imwrite(str(tmp), self.render()):
            raise UsageError(f"{path}: cannot write the PNG here; choose another output folder")
        tmp.replace(path)
        return path
