"""The paper's LiDAR baseline: an anomaly when most of the forward view is blocked close by.

REFERENCE.md: anomaly when 85 % of the forward 90 deg view is blocked within 0.3 m. Beam
i of a scan points at ``angle_min + i * angle_increment`` (0 rad is straight ahead); the
forward view is the beams within +-45 deg. Pure: arrays in, arrays out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class LidarBaseline:
    """The baseline's parameters (the paper's values by default)."""

    fov_deg: float = 90.0
    blocked_range_m: float = 0.3
    min_fraction: float = 0.85


def blocked_fraction(
    ranges_m: npt.ArrayLike, angle_min_rad: npt.ArrayLike, angle_increment_rad: npt.ArrayLike,
    baseline: LidarBaseline = LidarBaseline(),
) -> F64:
    """Per scan (rows of ``ranges_m``, (N, beams)), the fraction of the forward beams with
    a finite range below ``blocked_range_m``; NaN for a scan with no forward beam."""
    ranges = np.asarray(ranges_m, dtype=np.float64)
    if ranges.ndim != 2:
        raise ValueError(f"ranges of shape {ranges.shape}: expected (scans, beams)")
    start = np.asarray(angle_min_rad, dtype=np.float64).reshape(-1, 1)
    step = np.asarray(angle_increment_rad, dtype=np.float64).reshape(-1, 1)
    angles = start + np.arange(ranges.shape[1], dtype=np.float64) * step
    # The tolerance covers float32 angles in the messages (errors near 1e-7 rad), far
    # below a beam step (4e-3 rad on the UST-10LX).
    half = math.radians(baseline.fov_deg) / 2.0
    forward = np.abs(angles) <= half + 1e-6
    with np.errstate(invalid="ignore"):
        blocked = forward & np.isfinite(ranges) & (ranges < baseline.blocked_range_m)
    n_forward = forward.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n_forward > 0, blocked.sum(axis=1) / n_forward, np.nan)


def baseline_scores(fraction: npt.ArrayLike, baseline: LidarBaseline = LidarBaseline()) -> F64:
    """1.0 where the view is blocked (an anomaly), 0.0 where not, NaN where unknown: a
    score the model's alarm rule and matching take unchanged."""
    f = np.asarray(fraction, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(f), np.nan, (f >= baseline.min_fraction).astype(np.float64))
