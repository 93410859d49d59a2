"""Streaming alignment: messages in receive order in, labelled samples out, in small memory.

Messages arrive in receive-time order while their times (header stamps) may be earlier by
up to ``lag_ns``; a tick is aligned once every message that could precede it has arrived.
Aligned ticks wait in a short pending queue until enough future drive mode is known to
label them. Payloads are opaque (undecoded messages): nothing here decodes or does I/O.

The selection rule (``AlignSettings.select``) says which message of a stream a tick
takes: ``"stamp"``, the latest whose time (header stamp, see ``StampTracker``) is at or
before the tick; ``"receive"``, the latest received at or before the tick, which is what
an onboard node holds at that moment. Either way a message is stale when the tick is more
than the stream's ``max_age`` past its time.
"""

from __future__ import annotations

import bisect
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data.align.grid import NS_PER_S, tick_time_ns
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
    select: str = "stamp"  # or "receive"
    keep_all: bool = False  # hand on every tick, with its status, instead of dropping it
    label: bool = True  # False: no horizon labels (a tick is final once aligned)


SELECT_RULES = ("stamp", "receive")
# Statuses of the ticks handed on with keep_all (None: a sample).
NO_MODE, MANUAL, MISSING_INPUT, STALE_INPUT = "no_mode", "manual", "missing_input", "stale_input"


@dataclass(frozen=True)
class Sample:
    """One kept tick: the chosen payload per role, earlier camera frames still fresh enough
    to stand in for an undecodable one (newest first), and the tick's labels."""

    tick_ns: int
    inputs: dict[str, Any]
    camera_fallbacks: tuple[Any, ...]
    label: npt.NDArray[np.uint8]
    status: str | None = None  # with keep_all: why the tick is not a sample


@dataclass
class _Pending:
    tick_ns: int
    inputs: dict[str, Any]
    camera_fallbacks: tuple[Any, ...]
    status: str | None = None


@dataclass
class _Buffer:
    """One stream's recent messages, sorted by time."""

    times: list[int] = field(default_factory=list)  # the selection key
    payloads: list[Any] = field(default_factory=list)
    first_ns: int = _NEVER
    ages: list[int] | None = None  # by receive time: each message's own time, for its age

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
            if self.ages is not None:
                del self.ages[:index]


class StreamingAligner:
    """Feed ``push`` in receive order, then ``finish``; both return the samples now known.

    For the ``mode`` role the payload is a bool: autonomous or not. ``drops`` counts the
    dropped ticks per reason.
    """

    def __init__(self, settings: AlignSettings, ticks: Sequence[int] | None = None) -> None:
        """``ticks``: the tick times, ascending (replay's step clock, or an onboard node's
        endless one: any sequence); None: the ``rate_hz`` grid from the first time every
        stream has a message."""
        if settings.select not in SELECT_RULES:
            raise ValueError(f"selection rule {settings.select!r}: use "
                             f"{' or '.join(SELECT_RULES)}")
        self.s = settings
        self.drops: Counter[str] = Counter()
        self.n_ticks = 0
        self._by_receive = settings.select == "receive"
        self._bufs = {role: _Buffer(ages=[] if self._by_receive else None) for role in ROLES}
        self._ticks = ticks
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
        # Recording health (set by the caller to watch): each aligned tick's input ages
        # (-1: no message yet), and the dropped ticks as [first, last, reason] runs.
        self.ages: dict[str, list[int]] | None = None
        self.drop_runs: list[list[Any]] | None = None

    def _log_drop(self, first_ns: int, last_ns: int, reason: str) -> None:
        runs = self.drop_runs
        if runs is None:
            return
        if runs and runs[-1][2] == reason and runs[-1][0] <= first_ns <= runs[-1][1] + round(
                1.5 * NS_PER_S / self.s.rate_hz):
            runs[-1][1] = max(runs[-1][1], last_ns)
        else:
            runs.append([first_ns, last_ns, reason])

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
        if self._by_receive:  # messages come in receive order: appended, aged by their time
            if not times:
                buf.first_ns = receive_ns
            times.append(receive_ns)
            buf.payloads.append(payload)
            buf.ages.append(time_ns)  # type: ignore[union-attr]
        elif times and time_ns >= times[-1]:
            times.append(time_ns)
            buf.payloads.append(payload)
        else:
            buf.add(time_ns, payload)
        self._end_ns = max(self._end_ns, time_ns, receive_ns if self._by_receive else time_ns)
        self._watermark_ns = max(self._watermark_ns, receive_ns)
        mode_changed = role == "mode"
        if mode_changed:
            i = bisect.bisect_right(self._mode_times, time_ns)
            self._mode_times.insert(i, time_ns)
            self._mode_auto.insert(i, bool(payload))
            self._mode_last_ns = max(self._mode_last_ns, time_ns)
        # Every message that a tick at or before closed_ns could take has arrived.
        closed_ns = self._watermark_ns - (0 if self._by_receive else self.s.lag_ns) - 1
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
        self._advance(_NEVER - 1 if self._ticks is not None else self._end_ns)
        out = self._resolve(self._mode_last_ns)
        self.drops["censored_end"] += len(self._pending)
        if self._pending:
            self._log_drop(self._pending[0].tick_ns, self._pending[-1].tick_ns, "censored_end")
        self._pending.clear()
        return out

    def _try_start(self, closed_ns: int) -> None:
        if self._ticks is not None:
            if self._ticks:
                self._start_ns = self._next_tick_ns = self._ticks[0]
            return
        firsts = [buf.first_ns for buf in self._bufs.values()]
        if _NEVER in firsts:
            return
        start = max(firsts)
        if start <= closed_ns:
            self._start_ns = start
            self._next_tick_ns = start

    def _advance(self, closed_ns: int) -> bool:
        ticked = False
        ticks = self._ticks
        end_ns = _NEVER if ticks is not None else self._end_ns
        while self._next_tick_ns <= closed_ns and self._next_tick_ns <= end_ns:
            last_ns = min(closed_ns, end_ns)
            # Only a backlog of several ticks can hold a run worth counting in bulk (a gap):
            # while messages flow, at most a tick or two is aligned per message.
            if ticks is None and not self.s.keep_all and last_ns - self._next_tick_ns > (
                    2 * NS_PER_S / self.s.rate_hz):
                self._skip_stale_run(last_ns)
            self._align_tick(self._next_tick_ns)
            self._k += 1
            assert self._start_ns is not None
            if ticks is None:
                self._next_tick_ns = tick_time_ns(self._start_ns, self._k, self.s.rate_hz)
            else:
                self._next_tick_ns = ticks[self._k] if self._k < len(ticks) else _NEVER
            ticked = True
        return ticked

    def _skip_stale_run(self, last_ns: int) -> None:
        """Count, without aligning each, the ticks before the next one that could differ
        from this stale one (a gap in the streams, such as a clock that jumped ahead: a
        3 Hz grid over months would otherwise be walked tick by tick). Every message a
        tick at or before ``last_ns`` can take has arrived, so the run is known; the run's
        last tick is left to ``_align_tick``, which trims the buffers as before."""
        tick_ns = self._next_tick_ns
        reason_ends: int | None = None
        reason = ""
        earlier_onsets: list[int] = []
        for role, buf in self._bufs.items():
            times = buf.times
            i = bisect.bisect_right(times, tick_ns) - 1
            nxt = times[i + 1] if i + 1 < len(times) else _NEVER
            max_age = self.s.max_age_ns[role]
            age_from = -_NEVER if i < 0 else (times[i] if buf.ages is None else buf.ages[i])
            if i < 0 or tick_ns - age_from > max_age:  # stale until its next message
                reason_ends = min([nxt, *earlier_onsets])
                reason = f"stale_{role}"
                break
            earlier_onsets.append(min(age_from + max_age + 1, nxt))
        if reason_ends is None:
            return
        end_ns = min(reason_ends - 1, last_ns)  # the run's ticks are all <= end_ns
        assert self._start_ns is not None
        period = NS_PER_S / self.s.rate_hz
        k_end = self._k + max(int((end_ns - tick_ns) // period) - 1, 0)
        while tick_time_ns(self._start_ns, k_end + 1, self.s.rate_hz) <= end_ns:
            k_end += 1
        skipped = k_end - self._k  # ticks k .. k_end - 1; tick k_end is aligned as usual
        if skipped < 2:
            return
        self.n_ticks += skipped
        self._align_tick(tick_ns)  # counts the run's drop reason once, trims the buffers
        self.n_ticks -= 1
        self.drops[reason] += skipped - 1
        self._log_drop(tick_ns, tick_time_ns(self._start_ns, k_end - 1, self.s.rate_hz), reason)
        self._k = k_end
        self._next_tick_ns = tick_time_ns(self._start_ns, k_end, self.s.rate_hz)

    def _align_tick(self, tick_ns: int) -> None:
        self.n_ticks += 1
        inputs: dict[str, Any] = {}
        fallbacks: tuple[Any, ...] = ()
        stale: str | None = None
        stale_roles: list[str] = []
        for role, buf in self._bufs.items():
            i = bisect.bisect_right(buf.times, tick_ns) - 1
            max_age = self.s.max_age_ns[role]
            if i < 0:
                stale_roles.append(role)
                stale = stale or f"stale_{role}"
                if self.ages is not None:
                    self.ages[role].append(-1)
                continue
            age = tick_ns - (buf.times[i] if buf.ages is None else buf.ages[i])
            if self.ages is not None:
                self.ages[role].append(age)
            if age > max_age:
                stale_roles.append(role)
                stale = stale or f"stale_{role}"
            inputs[role] = buf.payloads[i]
            keep = bisect.bisect_left(buf.times, tick_ns - max_age, 0, i)
            if role == "camera":
                fallbacks = tuple(
                    p for k, p in zip(range(i - 1, keep - 1, -1), reversed(buf.payloads[keep:i]),
                                      strict=True)
                    if buf.ages is None or tick_ns - buf.ages[k] <= max_age)
            # Later ticks never need a message older than this tick's, bar a fresh fallback.
            buf.drop_before(keep)
        if stale is not None:
            self.drops[stale] += 1
            self._log_drop(tick_ns, tick_ns, stale)
        elif not inputs["mode"]:
            self.drops["not_autonomous"] += 1
            self._log_drop(tick_ns, tick_ns, "not_autonomous")
        else:
            self._pending.append(_Pending(tick_ns, inputs, fallbacks))
            return
        if self.s.keep_all:
            self._pending.append(_Pending(tick_ns, inputs, fallbacks,
                                          _status(inputs, stale_roles)))

    def _resolve(self, known_ns: int) -> list[Sample]:
        out: list[Sample] = []
        s = self.s
        while self._pending:
            tick = self._pending[0]
            if tick.status is not None or not s.label:
                out.append(Sample(tick.tick_ns, tick.inputs, tick.camera_fallbacks,
                                  np.zeros(s.horizon, np.uint8), tick.status))
                self._pending.pop(0)
                continue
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


def _status(inputs: dict[str, Any], stale_roles: list[str]) -> str:
    """Why a tick is not a sample, as replay reports it: the drive mode first (unknown,
    then manual), then a stream with no message yet, then a stale one."""
    if "mode" not in inputs:
        return NO_MODE
    if not inputs["mode"] and "mode" not in stale_roles:
        return MANUAL
    if any(role not in inputs for role in stale_roles):
        return MISSING_INPUT
    return STALE_INPUT if stale_roles else MANUAL
