"""Health findings as people and programs read them: one-line texts, the extraction's
summary line, the CI gate's failures, and the per-sample flags of the index."""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

_NS = 1_000_000_000
# Finding kinds whose spans flag the samples inside them (the index's health column).
FLAG_KINDS = ("camera_frozen", "camera_black", "camera_saturated", "lidar_blinded",
              "lidar_frozen", "plan_stale", "mode_flapping")
_WORDS = {
    "gap": "gap", "latency": "latency p99", "stamp_backwards": "stamps backwards",
    "stamp_jump": "stamp jump", "duplicates": "duplicates", "camera_frozen": "frozen",
    "camera_black": "black", "camera_saturated": "saturated", "lidar_blinded": "blinded",
    "lidar_frozen": "frozen", "plan_stale": "unchanged", "mode_flapping": "flapping",
    "stale_ticks": "stale, cost",
}


def clock(time_ns: int) -> str:
    """HH:MM:SS (UTC) of a time in ns since the epoch."""
    return dt.datetime.fromtimestamp(time_ns / _NS, tz=dt.UTC).strftime("%H:%M:%S")


def finding_text(f: dict[str, Any]) -> str:
    """``camera frozen 41.2 s at 12:03:10``; ``lidar stale, cost 12.0 % of ticks``."""
    what = f"{f['stream']} {_WORDS.get(f['kind'], f['kind'])}"
    value, unit = f["value"], f["unit"]
    if unit == "s":
        amount = f"{value:+.2f} s" if f["kind"] == "stamp_jump" else f"{value:.1f} s"
    elif unit == "fraction":
        amount = f"{100 * value:.1f} % of ticks"
    else:
        amount = f"{int(value)} {unit}"
    where = f" at {clock(int(f['start_ns']))}" if f.get("start_ns") is not None else ""
    return f"{what} {amount}{where}" + (" (fail)" if f.get("severity") == "fail" else "")


def summary_line(health: dict[str, Any] | None, most: int = 3) -> str:
    """``2 findings: camera frozen 41.2 s at 12:03:10, ...`` (the longest first), or
    ``no findings``; empty without a health report."""
    if not health:
        return ""
    found = list(health.get("findings", []))
    n = len(found) + sum(health.get("omitted", {}).values())
    if not n:
        return "no findings"
    ranked = sorted(found, key=lambda f: (f.get("severity") != "fail", -_weight(f)))
    texts = [finding_text(f) for f in ranked[:most]]
    more = ", ..." if n > most else ""
    return f"{n} finding{'s' if n != 1 else ''}: {', '.join(texts)}{more}"


def _weight(f: dict[str, Any]) -> float:
    return float(f["value"]) if f["unit"] == "s" else 0.5 * float(f["value"]) ** 0.5


def failing(health: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The findings past their ``fail`` threshold."""
    return [f for f in (health or {}).get("findings", []) if f.get("severity") == "fail"]


def sample_flags(stamps_ns: npt.NDArray[np.int64], health: dict[str, Any] | None
                 ) -> list[str]:
    """Per sample, the finding kinds whose spans hold its tick, comma-separated in
    ``FLAG_KINDS`` order (empty: none)."""
    flags: list[list[str]] = [[] for _ in range(len(stamps_ns))]
    spans = [(f["kind"], int(f["start_ns"]), int(f["end_ns"]))
             for f in (health or {}).get("findings", [])
             if f["kind"] in FLAG_KINDS and f.get("start_ns") is not None]
    for kind in FLAG_KINDS:
        for k, start, end in spans:
            if k != kind:
                continue
            inside = np.flatnonzero((stamps_ns >= start) & (stamps_ns < max(end, start + 1)))
            for i in inside.tolist():
                if not flags[i] or flags[i][-1] != kind:
                    flags[i].append(kind)
    return [",".join(f) for f in flags]


def lines(health: dict[str, Any] | None) -> Sequence[str]:
    """Each finding as a line of text."""
    return [finding_text(f) for f in (health or {}).get("findings", [])]
