"""The 2-D LiDAR (Hokuyo UST-10LX): 1081 beams over 270 deg, cast against the field's circles.

Each circle the plants leave in the scan plane is turned into the few beams it can hit
(its bearing +- its angular radius), and each of those beams gets the exact ray-circle
distance; a beam keeps its nearest hit. Beams that hit nothing within range read +inf
(REP 117). Ranges run from the right (angle_min = -135 deg) to the left. Scans are cast a
block at a time (``cast_scans``), element for element as one at a time.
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
    pose = np.array([[x_m, y_m, psi_rad]])
    scans = cast_scans(field, pose, noise=noise.reshape(1, N_BEAMS), occlusions=[occlusions])
    return np.asarray(scans[0], dtype=np.float32)


def cast_scans(
    field: Field, poses: F64, *, noise: F64,
    occlusions: Sequence[Sequence[tuple[Occlusion, float]]] = (),
) -> F32:
    """Ranges (n, 1081) float32 of the scans from ``poses`` (n, 3: x, y, heading), all cast
    at once; ``noise`` (n, 1081) in m, ``occlusions`` one list per scan (or none).

    Each scan's value equals ``cast_scan``'s for its pose: the arithmetic is the same,
    element for element, only spread over the scans together.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    n = len(poses)
    psi = poses[:, 2]
    # math.cos, as for one scan: numpy's vectorised cos may differ in the last bit.
    lx = poses[:, 0] + LIDAR_AHEAD_M * np.array([math.cos(p) for p in psi.tolist()])
    ly = poses[:, 1] + LIDAR_AHEAD_M * np.array([math.sin(p) for p in psi.tolist()])
    lo = np.searchsorted(field.circ_x, lx + WINDOW_M[0])
    hi = np.searchsorted(field.circ_x, lx + WINDOW_M[1])
    # Every (scan, circle in its window) pair, scan-major.
    sizes = hi - lo
    scan = np.repeat(np.arange(n), sizes)
    circle = np.arange(int(sizes.sum())) - np.repeat(np.cumsum(sizes) - sizes - lo, sizes)
    dx = field.circ_x[circle] - lx[scan]
    dy = field.circ_y[circle] - ly[scan]
    r = field.circ_r[circle]
    dist = np.hypot(dx, dy)
    ok = dist > r + RANGE_MIN_M
    dist, r, scan = dist[ok], r[ok], scan[ok]
    bearing = np.arctan2(dy[ok], dx[ok]) - psi[scan]
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    half = np.arcsin(r / dist)
    first = np.ceil((bearing - half - ANGLE_MIN) / ANGLE_INC).astype(np.int64)
    last = np.floor((bearing + half - ANGLE_MIN) / ANGLE_INC).astype(np.int64)
    first = first.clip(0, N_BEAMS)
    last = last.clip(-1, N_BEAMS - 1)
    count = (last - first + 1).clip(0, None)
    ranges = np.full(n * N_BEAMS, np.inf)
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
        np.minimum.at(ranges, scan[owner] * N_BEAMS + beam, hit)
    out = ranges.reshape(n, N_BEAMS)
    _far_rows(out, field, ly, psi)
    for k, active in enumerate(occlusions):
        for occ, progress in active:
            if occ.kind in ("lidar", "both"):
                _leaf_at_sensor(out[k], occ, progress)
    hit_any = np.isfinite(out)
    out[hit_any] += noise[hit_any]
    out[hit_any] = out[hit_any].clip(RANGE_MIN_M, None)
    out[out > RANGE_MAX_M] = np.inf
    return out.astype(np.float32)


def _far_rows(ranges: F64, field: Field, ly: F64, psi_rad: F64) -> None:
    """Beams that pass between the near plants stop in the dense rows behind them
    (``ranges`` (n, 1081), one scan a row, from ``ly`` and ``psi_rad`` (n,))."""
    n_near = 2 * N_ROWS_EACH_SIDE
    far = field.row_y[n_near:]
    left = float(far[far > 0].min())
    right = float(far[far < 0].max())
    scan, beam = np.nonzero(~np.isfinite(ranges))
    sin_phi = np.sin(ANGLES[beam] + psi_rad[scan])
    sin_phi = np.where(np.abs(sin_phi) < 1e-6, 1e-6, sin_phi)
    y = ly[scan]
    wall = np.where(sin_phi > 0, left - y, right - y) / sin_phi
    ranges[scan, beam] = np.where((wall > 0) & (wall <= RANGE_MAX_M), wall, np.inf)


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
