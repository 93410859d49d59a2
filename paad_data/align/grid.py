"""The 3 Hz tick grid and the causal as-of join, on arrays (no files, no clocks).

At a tick t each stream contributes its latest message with time <= t: what an onboard
node would have seen at t, never a future message.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

I64 = npt.NDArray[np.int64]
NS_PER_S = 1_000_000_000


def tick_time_ns(start_ns: int, k: int, rate_hz: float) -> int:
    """The time of tick ``k`` of a grid starting at ``start_ns`` (rounded to the ns)."""
    return start_ns + round(k * NS_PER_S / rate_hz)


def tick_grid(start_ns: int, end_ns: int, rate_hz: float) -> I64:
    """Every tick time from ``start_ns`` to ``end_ns`` inclusive, ``rate_hz`` apart."""
    if end_ns < start_ns:
        return np.zeros(0, dtype=np.int64)
    n = int((end_ns - start_ns) * rate_hz // NS_PER_S) + 2
    ticks = np.array([tick_time_ns(start_ns, k, rate_hz) for k in range(n)], dtype=np.int64)
    return ticks[ticks <= end_ns]


def asof_index(times_ns: npt.ArrayLike, ticks_ns: npt.ArrayLike) -> I64:
    """For each tick, the index of the latest time <= tick in sorted ``times_ns`` (-1: none)."""
    times = np.asarray(times_ns, dtype=np.int64)
    ticks = np.asarray(ticks_ns, dtype=np.int64)
    return (np.searchsorted(times, ticks, side="right") - 1).astype(np.int64)


def stale_mask(
    times_ns: npt.ArrayLike, index: npt.ArrayLike, ticks_ns: npt.ArrayLike, max_age_ns: int
) -> npt.NDArray[np.bool_]:
    """True where a tick has no message yet or its latest message is older than max_age."""
    times = np.asarray(times_ns, dtype=np.int64)
    idx = np.asarray(index, dtype=np.int64)
    ticks = np.asarray(ticks_ns, dtype=np.int64)
    missing = idx < 0
    age = ticks - times[np.where(missing, 0, idx)] if len(times) else np.zeros_like(ticks)
    return missing | (age > max_age_ns)


def grid_start_ns(first_times_ns: list[int]) -> int:
    """The first time every stream has a message: the latest of the streams' first times."""
    return max(first_times_ns)
