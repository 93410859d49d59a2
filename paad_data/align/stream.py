"""Streaming alignment: messages in receive order in, labelled samples out, in small memory.

Messages arrive in receive-time order while their times (header stamps) may be earlier by
up to ``lag_ns``; a tick is aligned once every message that could precede it has arrived.
Aligned ticks wait in a short pending queue until enough future drive mode is known to
label them. Payloads are opaque (undecoded messages): nothing here decodes or does I/O.
"""

from __future__ import annotations

import bisect
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data.align.grid import tick_time_ns
from paad_data.align.labels import horizon_end_ns, horizon_labels

ROLES = ("camera", "lidar", "plan", "mode")
_NEVER = np.iinfo(np.int64).max


@dataclass(frozen=True)
class AlignSettings:
    """What alignment needs from the config, in ns."""

    rate_hz: float
    horizon: int
    reaction_ns: int
    max_age_ns: dict[str, int]
    lag_ns: int


@dataclass(frozen=True)
class Sample:
    """One kept tick: the chosen payload per role, earlier camera frames still fresh enough
    to stand in for an undecodable one (newest first), and the tick's labels."""

    tick_ns: int
    inputs: dict[str, Any]
    camera_fallbacks: tuple[Any, ...]
    label: npt.NDArray[np.uint8]


@dataclass
class _Pending:
    tick_ns: int
    inputs: dict[str, Any]
    camera_fallbacks: tuple[Any, ...]


@dataclass
class _Buffer:
    """One stream's recent messages, sorted by time."""

    times: list[int] = field(default_factory=list)
    payloads: list[Any] = field(default_factory=list)
    first_ns: int = _NEVER

    def add(self, time_ns: int, payload: Any) -> None:
        self.first_ns = min(self.first_ns, time_ns)
        if not self.times or time_ns >= self.times[-1]:
            self.times.append(time_ns)
            self.payloads.append(payload)
        else:
            i = bisect.bisect_right(self.times, time_ns)
            self.times.insert(i, time_ns)
            self.payloads.insert(i, payload)

    def drop_before(self, index: int) -> None:
        if index > 0:
            del self.times[:index]
            del self.payloads[:index]


class StreamingAligner:
    """Feed ``push`` in receive order, then ``finish``; both return the samples now known.

    For the ``mode`` role the payload is a bool: autonomous or not. ``drops`` counts the
    dropped ticks per reason.
    """

    def __init__(self, settings: AlignSettings) -> None:
        self.s = settings
        self.drops: Counter[str] = Counter()
        self.n_ticks = 0
        self._bufs = {role: _Buffer() for role in ROLES}
        self._mode_times: list[int] = []
        self._mode_auto: list[bool] = []
        self._mode_last_ns = -_NEVER
        self._end_ns = -_NEVER
        self._watermark_ns = -_NEVER
        self._start_ns: int | None = None
        self._k = 0
        self._next_tick_ns = _NEVER
        self._pending: list[_Pending] = []
        self._finished = False

    @property
    def start_ns(self) -> int | None:
        """The first tick (the first time every stream has a message), once known."""
        return self._start_ns

    def silent_roles(self) -> list[str]:
        """The roles that have had no message yet."""
        return [role for role, buf in self._bufs.items() if buf.first_ns == _NEVER]

    def push(self, role: str, time_ns: int, receive_ns: int, payload: Any) -> list[Sample]:
        """Add one message; returns the samples this message made final."""
        # Called for every message of a recording: kept to plain comparisons and appends.
        buf = self._bufs[role]
        times = buf.times
        if times and time_ns >= times[-1]:
            times.append(time_ns)
            buf.payloads.append(payload)
        else:
            buf.add(time_ns, payload)
        self._end_ns = max(self._end_ns, time_ns)
        self._watermark_ns = max(self._watermark_ns, receive_ns)
        mode_changed = role == "mode"
        if mode_changed:
            i = bisect.bisect_right(self._mode_times, time_ns)
            self._mode_times.insert(i, time_ns)
            self._mode_auto.insert(i, bool(payload))
            self._mode_last_ns = max(self._mode_last_ns, time_ns)
        closed_ns = self._watermark_ns - self.s.lag_ns - 1
        if self._start_ns is None:
            self._try_start(closed_ns)
        next_ns = self._next_tick_ns
        ticked = next_ns <= closed_ns and next_ns <= self._end_ns and self._advance(closed_ns)
        if not (ticked or mode_changed) or not self._pending:
            return []
        return self._resolve(min(closed_ns, self._mode_last_ns))

    def finish(self) -> list[Sample]:
        """End of the recording: align the remaining ticks, censor the unknowable ones."""
        self._finished = True
        if self._start_ns is None:
            self._try_start(_NEVER)
        self._advance(self._end_ns)
        out = self._resolve(self._mode_last_ns)
        self.drops["censored_end"] += len(self._pending)
        self._pending.clear()
        return out

    def _try_start(self, closed_ns: int) -> None:
        firsts = [buf.first_ns for buf in self._bufs.values()]
        if _NEVER in firsts:
            return
        start = max(firsts)
        if start <= closed_ns:
            self._start_ns = start
            self._next_tick_ns = start

    def _advance(self, closed_ns: int) -> bool:
        ticked = False
        while self._next_tick_ns <= closed_ns and self._next_tick_ns <= self._end_ns:
            self._align_tick(self._next_tick_ns)
            self._k += 1
            assert self._start_ns is not None
            self._next_tick_ns = tick_time_ns(self._start_ns, self._k, self.s.rate_hz)
            ticked = True
        return ticked

    def _align_tick(self, tick_ns: int) -> None:
        self.n_ticks += 1
        inputs: dict[str, Any] = {}
        fallbacks: tuple[Any, ...] = ()
        stale: str | None = None
        for role, buf in self._bufs.items():
            i = bisect.bisect_right(buf.times, tick_ns) - 1
            max_age = self.s.max_age_ns[role]
            if stale is None and (i < 0 or tick_ns - buf.times[i] > max_age):
                stale = f"stale_{role}"
            if i < 0:
                continue
            inputs[role] = buf.payloads[i]
            keep = bisect.bisect_left(buf.times, tick_ns - max_age, 0, i)
            if role == "camera":
                fallbacks = tuple(reversed(buf.payloads[keep:i]))
            # Later ticks never need a message older than this tick's, bar a fresh fallback.
            buf.drop_before(keep)
        if stale is not None:
            self.drops[stale] += 1
        elif not inputs["mode"]:
            self.drops["not_autonomous"] += 1
        else:
            self._pending.append(_Pending(tick_ns, inputs, fallbacks))

    def _resolve(self, known_ns: int) -> list[Sample]:
        out: list[Sample] = []
        s = self.s
        while self._pending:
            tick = self._pending[0]
            dis = self._first_manual_after(tick.tick_ns, known_ns)
            if dis is None:
                if horizon_end_ns(tick.tick_ns, s.rate_hz, s.horizon, s.reaction_ns) > known_ns:
                    break
                dis = _NEVER
            label = horizon_labels(
                np.array([tick.tick_ns]), np.array([dis]), s.rate_hz, s.horizon, s.reaction_ns
            )[0]
            out.append(Sample(tick.tick_ns, tick.inputs, tick.camera_fallbacks, label))
            self._pending.pop(0)
        self._trim_mode()
        return out

    def _first_manual_after(self, tick_ns: int, known_ns: int) -> int | None:
        i = bisect.bisect_right(self._mode_times, tick_ns)
        for j in range(i, len(self._mode_times)):
            if self._mode_times[j] > known_ns:
                return None
            if not self._mode_auto[j]:
                return self._mode_times[j]
        return None

    def _trim_mode(self) -> None:
        oldest = self._pending[0].tick_ns if self._pending else self._next_tick_ns
        cut = bisect.bisect_right(self._mode_times, min(oldest, self._next_tick_ns))
        if cut > 64:
            del self._mode_times[:cut]
            del self._mode_auto[:cut]
