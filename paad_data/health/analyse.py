"""From what the monitor kept to the health report: pure functions on arrays.

The report (a shard's ``health`` attribute, ``inspect``'s health section) holds per
stream its rate, gaps, latency and stamp problems; per role the ages of the inputs the
ticks chose and the share of ticks it cost; the dropped ticks as runs; and the findings,
each ``{kind, stream, start_ns, end_ns, duration_s, value, unit, severity}`` (times in the
stream's own time, as alignment uses it; ``end_ns`` exclusive; None where the finding is a
count or a statistic and not a span).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from paad_data.config import HealthConfig

HEALTH_VERSION = 1
_NS = 1_000_000_000
MAX_LISTED = 50  # gaps, jumps and dropped-tick runs listed per stream (counts are whole)
I64 = npt.NDArray[np.int64]


class Span(NamedTuple):
    start_ns: int
    end_ns: int
    kind: str


def _s(ns: float) -> float:
    return round(float(ns) / _NS, 4)


def _finding(kind: str, stream: str, value: float, unit: str, fail: bool, *,
             start_ns: int | None = None, end_ns: int | None = None) -> dict[str, Any]:
    return {"kind": kind, "stream": stream, "start_ns": start_ns, "end_ns": end_ns,
            "duration_s": None if start_ns is None or end_ns is None
            else _s(end_ns - start_ns),
            "value": round(float(value), 4), "unit": unit,
            "severity": "fail" if fail else "warn"}


def median_period_ns(time_ns: I64) -> int:
    """The median step between a stream's messages (0 with fewer than two)."""
    steps = np.diff(time_ns)
    steps = steps[steps > 0]
    return int(np.median(steps)) if len(steps) else 0


def stream_report(stream: str, stamp: I64, receive: I64, time: I64, cfg: HealthConfig
                  ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One stream's timing statistics and findings: rate, gaps (over ``gap_factor``
    median periods), receive-minus-stamp latency, stamps that go backwards or jump,
    duplicates."""
    kept = time >= 0
    t = time[kept]
    findings: list[dict[str, Any]] = []
    stats: dict[str, Any] = {"messages": len(time), "duplicates": int((~kept).sum())}
    if stats["duplicates"]:
        findings.append(_finding("duplicates", stream, stats["duplicates"], "messages", False))
    if len(t) == 0:
        return stats, findings
    period = median_period_ns(t)
    span_ns = int(t[-1] - t[0])
    stats.update(first_ns=int(t[0]), last_ns=int(t[-1]), period_s=_s(period),
                 rate_hz=round((len(t) - 1) * _NS / span_ns, 3) if span_ns > 0 else None)
    steps = np.diff(t)
    # Gaps and stamp problems mean something for a stream published at a rate (a sensor,
    # a controller), not for events such as /rosout: 90 % of its steps within 2 periods.
    periodic = bool(len(steps) >= 2 and period > 0
                    and np.percentile(steps, 90) <= 2 * period)
    stats["periodic"] = periodic
    limit = max(cfg.gap_factor * period, cfg.gap_min_s * _NS)
    gap_at = np.flatnonzero(steps > limit) if periodic else np.zeros(0, int)
    stats["largest_gap_s"] = _s(steps.max()) if len(steps) else 0.0
    stats["gaps"] = len(gap_at)
    stats["gap_list"] = [[int(t[i]), int(t[i + 1])] for i in gap_at[:MAX_LISTED]]
    for i in gap_at:
        size = int(steps[i])
        findings.append(_finding("gap", stream, size / _NS, "s", size >= cfg.gap_fail_s * _NS,
                                 start_ns=int(t[i]), end_ns=int(t[i + 1])))
    has = stamp != 0
    lat = (receive[has] - stamp[has]).astype(np.float64)
    if len(lat):
        p50, p99 = np.percentile(lat, [50, 99])
        stats["latency_s"] = {"p50": _s(p50), "p99": _s(p99), "max": _s(lat.max()),
                              "min": _s(lat.min())}
        if p99 > cfg.latency_s * _NS:
            findings.append(_finding("latency", stream, p99 / _NS, "s",
                                     p99 > cfg.latency_fail_s * _NS))
    stamp_found = _stamp_findings(stream, (stamp[has], receive[has], time[has]), period, cfg,
                                  stats)
    return stats, findings + (stamp_found if periodic else [])


def _stamp_findings(stream: str, times: tuple[I64, I64, I64], period: int,
                    cfg: HealthConfig, stats: dict[str, Any]) -> list[dict[str, Any]]:
    """Stamps that go backwards, and stamp steps that differ from the receive steps by
    more than ``stamp_jump_s`` (placed one period after the message before);
    ``times``: header stamps, receive times, alignment times."""
    stamp, receive, time = times
    out: list[dict[str, Any]] = []
    if len(stamp) < 2:
        stats.update(backwards=0, jumps=0)
        return out
    step = np.diff(stamp)
    back = np.flatnonzero(step < 0)
    odd = np.diff(receive) - step
    jump = np.flatnonzero(np.abs(odd) > cfg.stamp_jump_s * _NS)
    before = np.where(time[:-1] >= 0, time[:-1], stamp[:-1])
    stats["backwards"] = len(back)
    stats["jumps"] = len(jump)
    stats["jump_list"] = [[int(before[i] + period), _s(-odd[i])] for i in jump[:MAX_LISTED]]
    if len(back):
        at = int(before[back[0]] + period)
        out.append(_finding("stamp_backwards", stream, len(back), "messages", False,
                            start_ns=at, end_ns=at))
    for i in jump[:MAX_LISTED]:
        at = int(before[i] + period)
        out.append(_finding("stamp_jump", stream, -odd[i] / _NS, "s", False,
                            start_ns=at, end_ns=at))
    return out


def run_findings(kind: str, stream: str, spans: Sequence[tuple[int, int, int]],
                 fail_s: float) -> list[dict[str, Any]]:
    """A finding per run (frozen, black, blinded, stale): its span and duration."""
    return [_finding(kind, stream, (end - start) / _NS, "s", end - start >= fail_s * _NS,
                     start_ns=start, end_ns=end) for start, end, _ in spans]


def autonomous_spans(times: I64, auto: npt.NDArray[np.bool_], end_ns: int
                     ) -> list[tuple[int, int]]:
    """``[start, end)`` of each autonomous period of a drive-mode log."""
    out: list[tuple[int, int]] = []
    start: int | None = None
    for t, a in zip(times.tolist(), auto.tolist(), strict=True):
        if a and start is None:
            start = t
        elif not a and start is not None:
            out.append((start, t))
            start = None
    if start is not None:
        out.append((start, max(end_ns, start)))
    return out


def clip_to(spans: Sequence[tuple[int, int, int]], allowed: Sequence[tuple[int, int]]
            ) -> list[tuple[int, int, int]]:
    """The parts of ``spans`` inside ``allowed`` (both sorted)."""
    out = []
    for start, end, n in spans:
        for a, b in allowed:
            lo, hi = max(start, a), min(end, b)
            if lo < hi:
                out.append((lo, hi, n))
    return out


def flapping(times: I64, auto: npt.NDArray[np.bool_], cfg: HealthConfig
             ) -> list[dict[str, Any]]:
    """Drive-mode flapping: ``flap_changes`` changes or more within ``flap_window_s``;
    a finding per cluster, from its first change to its last."""
    if len(times) < 2:
        return []
    changes = times[1:][auto[1:] != auto[:-1]]
    window = round(cfg.flap_window_s * _NS)
    marked = np.zeros(len(changes), bool)
    for i in range(len(changes)):
        j = int(np.searchsorted(changes, changes[i] + window, side="right"))
        if j - i >= cfg.flap_changes:
            marked[i:j] = True
    out: list[dict[str, Any]] = []
    idx = np.flatnonzero(marked)
    if not len(idx):
        return out
    groups = np.split(idx, np.flatnonzero(np.diff(changes[idx]) > window) + 1)
    for g in groups:
        start, end = int(changes[g[0]]), int(changes[g[-1]])
        out.append(_finding("mode_flapping", "mode", len(g), "changes",
                            len(g) >= cfg.flap_fail_changes, start_ns=start, end_ns=end))
    return out


def tick_report(ages: dict[str, list[int]], max_age_ns: dict[str, int], drops: dict[str, int],
                n_ticks: int, cfg: HealthConfig
                ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Per role, the ages of the messages the aligned ticks chose (p50/p99/max against
    ``max_age``) and the share of ticks dropped as stale for it."""
    out: dict[str, Any] = {}
    findings = []
    for role, values in ages.items():
        a = np.asarray(values, dtype=np.float64)
        a = a[a >= 0]
        entry: dict[str, Any] = {"max_age_s": _s(max_age_ns[role])}
        if len(a):
            p50, p99 = np.percentile(a, [50, 99])
            entry.update(age_p50_s=_s(p50), age_p99_s=_s(p99), age_max_s=_s(a.max()))
        cost = drops.get(f"stale_{role}", 0)
        share = cost / n_ticks if n_ticks else 0.0
        entry.update(stale_ticks=cost, stale_fraction=round(share, 4))
        out[role] = entry
        if share > cfg.stale_ticks_fraction:
            findings.append(_finding("stale_ticks", role, share, "fraction",
                                     share > cfg.stale_ticks_fail_fraction))
    return out, findings


def limit(findings: list[dict[str, Any]], per_kind: int = 20
          ) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """The findings in time order, at most ``per_kind`` (the largest) per stream and kind;
    and how many were left out of each."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for f in findings:
        groups.setdefault(f"{f['stream']}:{f['kind']}", []).append(f)
    kept: list[dict[str, Any]] = []
    omitted: dict[str, int] = {}
    for key, group in groups.items():
        if len(group) > per_kind:
            omitted[key] = len(group) - per_kind
        kept += sorted(group, key=lambda f: -abs(f["value"]))[:per_kind]
    kept.sort(key=lambda f: (f["start_ns"] is None, f["start_ns"] or 0, f["kind"], f["stream"]))
    return kept, omitted


def spans_of(health: dict[str, Any], kinds: Sequence[str] | None = None) -> list[Span]:
    """The spans of a health report's findings (optionally of some kinds only)."""
    out = []
    for f in health.get("findings", []):
        if f.get("start_ns") is None or (kinds is not None and f["kind"] not in kinds):
            continue
        out.append(Span(int(f["start_ns"]), int(f["end_ns"]), f"{f['stream']}:{f['kind']}"
                        if f["kind"] in ("gap", "stale_ticks") else f["kind"]))
    return out
