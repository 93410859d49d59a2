"""Whole-recording alignment on arrays: the plain statement of what the streaming aligner
computes, used to check it and to explain it. Needs every message time in memory."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from paad_data.align.grid import I64, NS_PER_S, tick_time_ns
from paad_data.align.labels import (
    censored,
    disengagements,
    horizon_labels,
    next_disengagement,
)
from paad_data.align.stream import ROLES, AlignSettings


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


@dataclass(frozen=True)
class BatchResult:
    """The kept ticks, the index of each role's chosen message per kept tick, the labels."""

    ticks_ns: I64
    chosen: dict[str, I64]
    labels: npt.NDArray[np.uint8]
    drops: dict[str, int]


def align_batch(
    times_ns: dict[str, npt.ArrayLike], mode_autonomous: npt.ArrayLike, settings: AlignSettings
) -> BatchResult:
    """Align sorted per-role message times; ``mode_autonomous`` runs along ``times_ns['mode']``."""
    times = {role: np.asarray(times_ns[role], dtype=np.int64) for role in ROLES}
    auto = np.asarray(mode_autonomous, dtype=bool)
    empty = BatchResult(np.zeros(0, np.int64), {}, np.zeros((0, settings.horizon), np.uint8), {})
    if any(len(t) == 0 for t in times.values()):
        return empty
    start = grid_start_ns([int(t[0]) for t in times.values()])
    end = max(int(t[-1]) for t in times.values())
    ticks = tick_grid(start, end, settings.rate_hz)
    keep = np.ones(len(ticks), dtype=bool)
    drops: Counter[str] = Counter()
    chosen = {}
    for role in ROLES:
        idx = asof_index(times[role], ticks)
        chosen[role] = idx
        stale = stale_mask(times[role], idx, ticks, settings.max_age_ns[role]) & keep
        drops[f"stale_{role}"] += int(stale.sum())
        keep &= ~stale
    manual = keep & ~auto[chosen["mode"]]
    drops["not_autonomous"] += int(manual.sum())
    keep &= ~manual
    nxt = next_disengagement(ticks, disengagements(times["mode"], auto))
    cens = keep & censored(
        ticks, nxt, int(times["mode"][-1]), rate_hz=settings.rate_hz, horizon=settings.horizon,
        reaction_ns=settings.reaction_ns,
    )
    drops["censored_end"] += int(cens.sum())
    keep &= ~cens
    labels = horizon_labels(
        ticks[keep], nxt[keep], settings.rate_hz, settings.horizon, settings.reaction_ns
    )
    return BatchResult(
        ticks[keep], {r: c[keep] for r, c in chosen.items()}, labels,
        {k: v for k, v in drops.items() if v},
    )
