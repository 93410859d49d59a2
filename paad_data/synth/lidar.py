"""The 2-D LiDAR (Hokuyo UST-10LX): 1081 beams over 270 deg, cast against the field's circles.

Each circle the plants leave in the scan plane is turned into the few beams it can hit
(its bearing +- its angular radius), and each of those beams gets the exact ray-circle
distance; a beam keeps its nearest hit. Beams that hit nothing within range read +inf
(REP 117). Ranges run from the right (angle_min = -135 deg) to the left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from paad_data.synth.robot import Occlusion
from paad_data.synth.world import N_ROWS_EACH_SIDE, Field

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]

N_BEAMS = 1081
ANGLE_MIN = -math.radians(135.0)
ANGLE_MAX = math.radians(135.0)
ANGLE_INC = math.radians(0.25)
RANGE_MIN_M = 0.02
RANGE_MAX_M = 30.0
LIDAR_AHEAD_M = 0.2
WINDOW_M = (-1.5, 7.0)
ANGLES = ANGLE_MIN + ANGLE_INC * np.arange(N_BEAMS)


def cast_scan(
    field: Field, x_m: float, y_m: float, psi_rad: float, *, noise: F64,
    occlusions: Sequence[tuple[Occlusion, float]] = (),
) -> F32:
    """Ranges (1081,) float32 metres from robot pose (x, y, heading); ``noise`` (1081,) in m."""
    lx = x_m + LIDAR_AHEAD_M * math.cos(psi_rad)
    ly = y_m + LIDAR_AHEAD_M * math.sin(psi_rad)
    lo, hi = np.searchsorted(field.circ_x, [lx + WINDOW_M[0], lx + WINDOW_M[1]])
    dx = field.circ_x[lo:hi] - lx
    dy = field.circ_y[lo:hi] - ly
    r = field.circ_r[lo:hi]
    dist = np.hypot(dx, dy)
    ok = dist > r + RANGE_MIN_M
    dist, r = dist[ok], r[ok]
    bearing = np.arctan2(dy[ok], dx[ok]) - psi_rad
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    half = np.arcsin(r / dist)
    first = np.ceil((bearing - half - ANGLE_MIN) / ANGLE_INC).astype(np.int64)
    last = np.floor((bearing + half - ANGLE_MIN) / ANGLE_INC).astype(np.int64)
    first = first.clip(0, N_BEAMS)
    last = last.clip(-1, N_BEAMS - 1)
    count = (last - first + 1).clip(0, None)
    ranges = np.full(N_BEAMS, np.inf)
    total = int(count.sum())
    if total:
        owner = np.repeat(np.arange(len(count)), count)
        offset = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
        beam = first[owner] + offset
        delta = ANGLES[beam] - bearing[owner]
        d = dist[owner]
        along = d * np.cos(delta)
        across2 = (d * np.sin(delta)) ** 2
        hit = along - np.sqrt(np.maximum(r[owner] ** 2 - across2, 0.0))
        np.minimum.at(ranges, beam, hit)
    _far_rows(ranges, field, ly, psi_rad)
    for occ, progress in occlusions:
        if occ.kind in ("lidar", "both"):
            _leaf_at_sensor(ranges, occ, progress)
    hit_any = np.isfinite(ranges)
    ranges[hit_any] += noise[hit_any]
    ranges[hit_any] = ranges[hit_any].clip(RANGE_MIN_M, None)
    ranges[ranges > RANGE_MAX_M] = np.inf
    return ranges.astype(np.float32)


def _far_rows(ranges: F64, field: Field, ly: float, psi_rad: float) -> None:
    """Beams that pass between the near plants stop in the dense rows behind them."""
    n_near = 2 * N_ROWS_EACH_SIDE
    far = field.row_y[n_near:]
    left = float(far[far > 0].min())
    right = float(far[far < 0].max())
    miss = ~np.isfinite(ranges)
    sin_phi = np.sin(ANGLES[miss] + psi_rad)
    sin_phi = np.where(np.abs(sin_phi) < 1e-6, 1e-6, sin_phi)
    wall = np.where(sin_phi > 0, left - ly, right - ly) / sin_phi
    ranges[miss] = np.where((wall > 0) & (wall <= RANGE_MAX_M), wall, np.inf)


def _leaf_at_sensor(ranges: F64, occ: Occlusion, progress: float) -> None:
    """A leaf a few centimetres from the sensor blocks a sector that opens and closes."""
    grow = math.sin(math.pi * min(max(progress, 0.0), 1.0))
    half = 0.5 * occ.width_rad * (0.3 + 0.7 * grow)
    inside = np.abs(ANGLES - occ.bearing_rad) <= half
    # The leaf is curved: nearest at the middle of the sector.
    rel = (ANGLES[inside] - occ.bearing_rad) / max(half, 1e-6)
    leaf = 0.06 + 0.18 * rel**2 + 0.1 * (1.0 - grow)
    np.minimum(ranges[inside], leaf, out=leaf)
    ranges[inside] = leaf
