"""Whole-recording alignment on arrays: the plain statement of what the streaming aligner
computes, used to check it and to explain it. Needs every message time in memory."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from paad_data.align.grid import I64, asof_index, grid_start_ns, stale_mask, tick_grid
from paad_data.align.labels import (
    censored,
    disengagements,
    horizon_labels,
    next_disengagement,
)
from paad_data.align.stream import ROLES, AlignSettings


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
