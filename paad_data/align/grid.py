"""The tick grid: tick k of a grid at ``rate_hz`` from ``start_ns`` (no files, no clocks).
The streaming aligner (``align.stream``) joins each stream to these ticks causally."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

I64 = npt.NDArray[np.int64]
NS_PER_S = 1_000_000_000


def tick_time_ns(start_ns: int, k: int, rate_hz: float) -> int:
    """The time of tick ``k`` of a grid starting at ``start_ns`` (rounded to the ns)."""
    return start_ns + round(k * NS_PER_S / rate_hz)
