"""The simulated field: knobs, the day's weather, and the plants shared by camera and LiDAR.

World frame: X metres along the rows (the driving direction), Y metres to the left, Z up.
The robot's lane is centred on Y = 0; crop rows stand at Y = +-spacing/2, +-3 spacing/2, ...
Every plant is a set of *strokes* (a stem, leaves, weeds): 3-point polylines in 3-D with a
width. The camera draws the strokes; the LiDAR casts against the circles the strokes leave
in its scan plane. One geometry, two sensors, so they always agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

LIDAR_HEIGHT_M = 0.20
LIDAR_BAND_M = 0.07  # strokes within this height of the scan plane are seen by the LiDAR
N_ROWS_EACH_SIDE = 2  # rows with individual plants; farther rows are a foliage band
STEM_VIEW_M = 7.5
LEAF_VIEW_M = 3.5


@dataclass(frozen=True)
class Knobs:
    """The simulator's settings. ``None`` means "drawn from the day" (weather, weediness)."""

    speed_mps: float = 0.6
    row_spacing_m: float = 0.76
    plant_spacing_m: float = 0.17
    # Mean seconds of autonomous driving between events, at a weediness of 0.5.
    failure_every_s: float = 14.0
    near_miss_every_s: float = 45.0
    occlusion_every_s: float = 35.0
    reaction_s: tuple[float, float] = (0.3, 1.5)
    reposition_s: tuple[float, float] = (4.0, 8.0)
    weediness: float | None = None  # 0 (clean) .. 1 (very weedy)
    brightness: float | None = None  # 0.55 (overcast dawn) .. 1.25 (bright noon)
    jpeg_quality: int = 85
    failures: bool = True  # False: perception errors never happen (near misses still do)
    # True: the camera draws stems and rows only, without leaves, weeds or noise (about
    # 3x faster; same geometry and LiDAR). For tests that do not look at the pixels.
    draft_camera: bool = False


@dataclass(frozen=True)
class DayStyle:
    """What makes one day differ from another: light, colour cast and weeds."""

    brightness: float
    warmth: float  # -1 cool/blue .. +1 warm/yellow
    weediness: float
    soil_bgr: tuple[int, int, int]
    leaf_bgr: tuple[int, int, int]


def day_style(seed: int, day_index: int, knobs: Knobs) -> DayStyle:
    """The weather and weediness of a day: a pure function of (seed, day)."""
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, day_index, 7])))
    brightness = float(rng.uniform(0.6, 1.2))
    warmth = float(rng.uniform(-1.0, 1.0))
    weediness = float(rng.beta(1.2, 1.2))
    soil = (int(rng.integers(40, 70)), int(rng.integers(70, 100)), int(rng.integers(100, 140)))
    leaf = (int(rng.integers(30, 60)), int(rng.integers(120, 170)), int(rng.integers(50, 100)))
    return DayStyle(
        brightness=knobs.brightness if knobs.brightness is not None else brightness,
        warmth=warmth,
        weediness=knobs.weediness if knobs.weediness is not None else weediness,
        soil_bgr=soil,
        leaf_bgr=leaf,
    )


@dataclass(frozen=True)
class Field:
    """The plants of one recording as strokes, sorted by their base X.

    ``points`` (K, 3, 3): three 3-D points per stroke; ``width_m`` (K,); ``shade`` (K,) an
    index into the colour table (0 stem, 1-2 leaf, 3 weed); ``base_x`` (K,) for windowing;
    ``view_m`` (K,): the camera draws a stroke only this far ahead (a leaf of the outer row,
    hidden behind the inner one, gets 0; far leaves are a pixel wide and blend into walls).
    The LiDAR circles (M,) ``circ_x``, ``circ_y``, ``circ_r`` are sorted by X.
    """

    points: F64
    width_m: F64
    shade: I64
    base_x: F64
    view_m: F64
    circ_x: F64
    circ_y: F64
    circ_r: F64
    row_y: F64  # every row's lateral position; the first 2 * N_ROWS_EACH_SIDE have plants


def build_field(rng: np.random.Generator, length_m: float, style: DayStyle, knobs: Knobs) -> Field:
    """Plants along ``length_m`` metres of rows (plus margins), and weeds by weediness."""
    x0, x1 = -6.0, length_m + 14.0
    half = knobs.row_spacing_m / 2.0
    strokes: list[F64] = []
    widths: list[F64] = []
    shades: list[I64] = []
    views: list[F64] = []
    for k in range(N_ROWS_EACH_SIDE):
        for side in (-1.0, 1.0):
            row_y = side * (half + k * knobs.row_spacing_m)
            n = int((x1 - x0) / knobs.plant_spacing_m)
            xs = x0 + np.arange(n) * knobs.plant_spacing_m + rng.normal(0.0, 0.03, n)
            xs = xs[rng.random(n) > 0.06]  # a few plants missing
            ys = row_y + rng.normal(0.0, 0.02, len(xs))
            p, w, s = _plants(rng, xs, ys, side)
            strokes.append(p)
            widths.append(w)
            shades.append(s)
            stem_view = STEM_VIEW_M if k == 0 else LEAF_VIEW_M
            views.append(np.where(s == 0, stem_view, LEAF_VIEW_M if k == 0 else 0.0))
    p, w, s = _weeds(rng, x0, x1, half, style.weediness)
    strokes.append(p)
    widths.append(w)
    shades.append(s)
    views.append(np.full(len(s), LEAF_VIEW_M))
    points = np.concatenate(strokes)
    order = np.argsort(points[:, 0, 0], kind="stable")
    points = points[order]
    width = np.concatenate(widths)[order]
    shade = np.concatenate(shades)[order]
    view = np.concatenate(views)[order]
    cx, cy, cr = _scan_circles(points, width)
    rows = [s * (half + k * knobs.row_spacing_m) for k in range(6) for s in (-1, 1)]
    return Field(points, width, shade, points[:, 0, 0].copy(), view, cx, cy, cr, np.array(rows))


def _plants(
    rng: np.random.Generator, xs: F64, ys: F64, side: float
) -> tuple[F64, F64, I64]:
    """A stem plus 3 leaves per plant; leaves reach into the lanes on either side."""
    n = len(xs)
    height = rng.uniform(1.0, 1.8, n)
    stem = np.zeros((n, 3, 3))
    stem[:, :, 0] = xs[:, None]
    stem[:, :, 1] = ys[:, None]
    stem[:, 1, 2] = height / 2
    stem[:, 2, 2] = height
    stem_w = rng.uniform(0.015, 0.025, n)
    n_leaf = 3
    lx = np.repeat(xs, n_leaf)
    ly = np.repeat(ys, n_leaf)
    m = len(lx)
    z0 = rng.uniform(0.1, 1.1, m)
    length = rng.uniform(0.08, 0.26, m)
    # Half the leaves point into the robot's lane (towards Y = 0).
    toward = np.where(rng.random(m) < 0.5, -side, side)
    ang = rng.normal(0.0, 0.6, m)
    dy = toward * length * np.cos(ang)
    dx = length * np.sin(ang)
    droop = rng.uniform(0.02, 0.2, m)
    leaf = np.empty((m, 3, 3))
    leaf[:, 0] = np.stack([lx, ly, z0], axis=1)
    leaf[:, 1] = np.stack([lx + 0.55 * dx, ly + 0.55 * dy, z0 + 0.03], axis=1)
    leaf[:, 2] = np.stack([lx + dx, ly + dy, np.maximum(z0 - droop, 0.02)], axis=1)
    leaf_w = rng.uniform(0.02, 0.04, m)
    leaf_shade = 1 + rng.integers(0, 2, m)
    return (
        np.concatenate([stem, leaf]),
        np.concatenate([stem_w, leaf_w]),
        np.concatenate([np.zeros(n, np.int64), leaf_shade]),
    )


def _weeds(
    rng: np.random.Generator, x0: float, x1: float, half: float, weediness: float
) -> tuple[F64, F64, I64]:
    """Weeds in the lane, mostly near the rows; up to about 1.5 per metre on the weediest day."""
    n = int(rng.poisson(1.5 * weediness * (x1 - x0)))
    xs = rng.uniform(x0, x1, n)
    ys = rng.choice([-1.0, 1.0], n) * rng.uniform(half * 0.45, half * 0.95, n)
    tall = rng.uniform(0.04, 0.3, n)
    lean = rng.normal(0.0, 0.05, (n, 2))
    pts = np.empty((n, 3, 3))
    pts[:, 0] = np.stack([xs, ys, np.zeros(n)], axis=1)
    pts[:, 1] = np.stack([xs + lean[:, 0] / 2, ys + lean[:, 1] / 2, tall / 2], axis=1)
    pts[:, 2] = np.stack([xs + lean[:, 0], ys + lean[:, 1], tall], axis=1)
    return pts, rng.uniform(0.025, 0.06, n), np.full(n, 3, np.int64)


def _scan_circles(points: F64, width: F64) -> tuple[F64, F64, F64]:
    """Where the strokes cut the LiDAR's scan plane, as circles (x, y, radius) sorted by x."""
    xs: list[F64] = []
    ys: list[F64] = []
    rs: list[F64] = []
    for a, b in ((0, 1), (1, 2)):
        pa, pb = points[:, a], points[:, b]
        za, zb = pa[:, 2], pb[:, 2]
        dz = np.where(np.abs(zb - za) < 1e-9, 1e-9, zb - za)
        t_a = (LIDAR_HEIGHT_M - LIDAR_BAND_M - za) / dz
        t_b = (LIDAR_HEIGHT_M + LIDAR_BAND_M - za) / dz
        t_lo = np.minimum(t_a, t_b).clip(0.0, 1.0)
        t_hi = np.maximum(t_a, t_b).clip(0.0, 1.0)
        near = t_lo < t_hi
        # A segment crossing the band leaves circles at 4 points of its part inside it.
        for frac in np.linspace(0.0, 1.0, 4):
            t = (t_lo + frac * (t_hi - t_lo))[near, None]
            q = pa[near] + t * (pb[near] - pa[near])
            keep = np.ones(len(q), dtype=bool)
            xs.append(q[keep, 0])
            ys.append(q[keep, 1])
            rs.append(width[near][keep] / 2)
    x, y, r = np.concatenate(xs), np.concatenate(ys), np.concatenate(rs)
    # Vertical stems leave the same circle several times: keep one per centimetre cell.
    cell = np.round(x * 100).astype(np.int64) * 1_000_003 + np.round(y * 100).astype(np.int64)
    _, first = np.unique(cell, return_index=True)
    x, y, r = x[first], y[first], r[first]
    order = np.argsort(x, kind="stable")
    return x[order], y[order], r[order]
