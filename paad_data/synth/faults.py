"""Stream faults injected into a synthetic recording at known times, to test the
recording-health findings against truth (docs/health.md).

Faults act on the messages as they are written, after the simulation: a frozen camera
republishes the last frame before the fault with new stamps; a blinded LiDAR reads
``range_max`` on every beam; a clock jump adds ``jump_s`` to every header stamp from then
on (receive times stay); a stale plan republishes the last plan before the fault; a
flapping drive mode alternates manual and autonomous on every message. No fault, no
change: the recording is the one written without this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from paad_data.errors import UsageError
from paad_data.synth import messages as m
from paad_data.synth.lidar import N_BEAMS, RANGE_MAX_M

_NS = 1_000_000_000
ROLE_OF = {"camera_freeze": m.CAMERA, "lidar_blind": m.LIDAR, "plan_stale": m.PLAN,
           "mode_flap": m.MODE, "clock_jump": None}
KINDS = tuple(ROLE_OF)


@dataclass(frozen=True)
class Fault:
    """One fault from ``start_s`` to ``end_s`` (seconds from the recording's start, by
    header stamp); a ``clock_jump`` happens at ``start_s`` and lasts, by ``jump_s``."""

    kind: str
    start_s: float
    end_s: float = 0.0
    jump_s: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ROLE_OF:
            raise UsageError(f"fault {self.kind!r}: use one of {', '.join(KINDS)}")
        if self.kind != "clock_jump" and not self.end_s > self.start_s >= 0:
            raise UsageError(f"fault {self.kind} {self.start_s}..{self.end_s} s: give "
                             "0 <= start < end")


def check_faults(faults: Sequence[Fault], duration_s: float, minutes: float) -> None:
    """Refuse a fault that starts at or after the recording's end (it would change
    nothing); one that ends after it is clipped there (the sidecar's ``clipped_at``)."""
    for f in faults:
        if f.start_s >= duration_s:
            span = (f"at {f.start_s:g} s" if f.kind == "clock_jump"
                    else f"{f.start_s:g}..{f.end_s:g} s")
            raise UsageError(
                f"fault {f.kind} {span}: starts at or after the end of the {duration_s:g} s "
                f"recording (minutes={minutes:g}); give a start below {duration_s:g} s or "
                "a longer recording")


@dataclass
class _State:
    fault: Fault
    start_ns: int
    end_ns: int
    held: Any = None  # the payload a frozen stream repeats
    first: dict[str, int] = field(default_factory=dict)  # role -> first affected stamp
    last: dict[str, int] = field(default_factory=dict)
    count: dict[str, int] = field(default_factory=dict)


class FaultInjector:
    """Applies faults to each outgoing message's stamp and payload, in writing order."""

    def __init__(self, faults: Sequence[Fault], start_ns: int, end_ns: int | None = None
                 ) -> None:
        self.states = [_State(f, start_ns + round(f.start_s * _NS),
                              start_ns + round(f.end_s * _NS)) for f in faults]
        self.end_ns = end_ns  # the recording's end: a fault's span is clipped there

    def apply(self, role: str, stamp_ns: int, payload: Any) -> tuple[int, Any]:
        """The message's (stamp, payload) with the faults applied; ``stamp_ns`` is the
        simulation's stamp, by which every fault is timed."""
        out_stamp = stamp_ns
        for st in self.states:
            kind = st.fault.kind
            if kind == "clock_jump":
                if stamp_ns >= st.start_ns:
                    self._hit(st, role, stamp_ns)
                    out_stamp += round(st.fault.jump_s * _NS)
                continue
            if role != ROLE_OF[kind]:
                continue
            if stamp_ns < st.start_ns:
                st.held = payload
                continue
            if stamp_ns >= st.end_ns:
                continue
            n = st.count.get(role, 0)
            self._hit(st, role, stamp_ns)
            if kind in ("camera_freeze", "plan_stale") and st.held is not None:
                payload = st.held
            elif kind == "lidar_blind":
                payload = np.full(N_BEAMS, RANGE_MAX_M, dtype=np.float32)
            elif kind == "mode_flap":
                payload = 1 if n % 2 == 0 else 2
        return out_stamp, payload

    @staticmethod
    def _hit(st: _State, role: str, stamp_ns: int) -> None:
        st.first.setdefault(role, stamp_ns)
        st.last[role] = stamp_ns
        st.count[role] = st.count.get(role, 0) + 1

    def truth(self, recording_start_ns: int) -> list[dict[str, Any]]:
        """The sidecar's ``faults``: each fault as asked (with ``clipped_at``, the
        recording's end, where it ends later), and per role the first and last message it
        changed (simulation stamps) and how many."""
        def at(ns: int) -> dict[str, float | int]:
            return {"ns": ns, "s": round((ns - recording_start_ns) / _NS, 6)}

        out = []
        for st in self.states:
            f = st.fault
            entry: dict[str, Any] = {"kind": f.kind, "start": at(st.start_ns)}
            if f.kind == "clock_jump":
                entry["jump_s"] = f.jump_s
            else:
                entry["end"] = at(st.end_ns)
                if self.end_ns is not None and st.end_ns > self.end_ns:
                    entry["clipped_at"] = at(self.end_ns)  # the recording ended first
            entry["messages"] = {role: {"first": at(st.first[role]), "last": at(st.last[role]),
                                        "count": st.count[role]} for role in st.first}
            out.append(entry)
        return out


def parse_fault(text: str) -> Fault:
    """``KIND:START:END`` or ``clock_jump:AT:JUMP`` (seconds), as ``synth --fault`` takes."""
    parts = text.split(":")
    try:
        if parts[0] == "clock_jump" and len(parts) == 3:
            return Fault("clock_jump", float(parts[1]), jump_s=float(parts[2]))
        if len(parts) == 3:
            return Fault(parts[0], float(parts[1]), float(parts[2]))
    except ValueError:
        pass
    spans = ", ".join(k for k in KINDS if k != "clock_jump")
    raise UsageError(f"--fault {text}: give KIND:START_S:END_S (kinds: {spans}) or "
                     "clock_jump:AT_S:JUMP_S")
