"""Disengagements and the horizon labels built from the drive mode (REFERENCE.md).

A disengagement is the first manual message after an autonomous one. For a tick t with
d the first disengagement after t, label step k is 1 when ``t + k/rate >= d - reaction``.
A tick whose horizon outlasts what is known of the drive mode, with no disengagement in
between, has an unknown future: it is censored (dropped, never labelled normal).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from paad_data.align.grid import I64, NS_PER_S

NO_DISENGAGEMENT = np.iinfo(np.int64).max


def disengagements(mode_times_ns: npt.ArrayLike, autonomous: npt.ArrayLike) -> I64:
    """Times of the manual messages that directly follow an autonomous one (time order)."""
    times = np.asarray(mode_times_ns, dtype=np.int64)
    auto = np.asarray(autonomous, dtype=bool)
    if len(times) < 2:
        return np.zeros(0, dtype=np.int64)
    first_manual = ~auto[1:] & auto[:-1]
    return np.asarray(times[1:][first_manual], dtype=np.int64)


def next_disengagement(ticks_ns: npt.ArrayLike, disengage_ns: npt.ArrayLike) -> I64:
    """For each tick, the first disengagement strictly after it (NO_DISENGAGEMENT: none)."""
    ticks = np.asarray(ticks_ns, dtype=np.int64)
    dis = np.asarray(disengage_ns, dtype=np.int64)
    pos = np.searchsorted(dis, ticks, side="right")
    padded = np.append(dis, NO_DISENGAGEMENT)
    return padded[pos].astype(np.int64)


def step_offsets_ns(rate_hz: float, horizon: int) -> I64:
    """The time of each horizon step after its tick: ``k / rate_hz`` in ns."""
    return np.array([round(k * NS_PER_S / rate_hz) for k in range(horizon)], dtype=np.int64)


def horizon_labels(
    ticks_ns: npt.ArrayLike,
    next_disengage_ns: npt.ArrayLike,
    rate_hz: float,
    horizon: int,
    reaction_ns: int,
) -> npt.NDArray[np.uint8]:
    """``(N, horizon)`` uint8: 1 where ``t + k/rate >= d - reaction``, else 0."""
    ticks = np.asarray(ticks_ns, dtype=np.int64)
    dis = np.asarray(next_disengage_ns, dtype=np.int64)
    onset = np.where(dis == NO_DISENGAGEMENT, NO_DISENGAGEMENT, dis - reaction_ns)
    steps = ticks[:, None] + step_offsets_ns(rate_hz, horizon)[None, :]
    return (steps >= onset[:, None]).astype(np.uint8)


def horizon_end_ns(tick_ns: int, rate_hz: float, horizon: int, reaction_ns: int) -> int:
    """The latest drive-mode time that can change tick ``tick_ns``'s labels."""
    return tick_ns + round((horizon - 1) * NS_PER_S / rate_hz) + reaction_ns


def censored(
    ticks_ns: npt.ArrayLike,
    next_disengage_ns: npt.ArrayLike,
    known_until_ns: int,
    *,
    rate_hz: float,
    horizon: int,
    reaction_ns: int,
) -> npt.NDArray[np.bool_]:
    """True where no disengagement is known and the horizon outlasts ``known_until_ns``."""
    ticks = np.asarray(ticks_ns, dtype=np.int64)
    dis = np.asarray(next_disengage_ns, dtype=np.int64)
    ends = ticks + round((horizon - 1) * NS_PER_S / rate_hz) + reaction_ns
    return (dis > known_until_ns) & (ends > known_until_ns)
