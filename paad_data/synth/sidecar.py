"""The ground-truth sidecar ``<recording name>.truth.json`` written beside each recording."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data.synth.messages import MSGTYPES, RATES_HZ, ROLES, TOPICS
from paad_data.synth.robot import MODE_EVERY, SIM_RATE_HZ, Drive
from paad_data.synth.world import DayStyle, Knobs

TRUTH_SUFFIX = ".truth.json"
TRUTH_VERSION = 1


def truth_path(recording: Path) -> Path:
    """Where the sidecar of ``recording`` (a file or a ROS2 bag folder) lives."""
    return recording.with_name(recording.name + TRUTH_SUFFIX)


def read_truth(recording: Path) -> dict[str, Any]:
    """The sidecar of ``recording`` as a dict."""
    data: dict[str, Any] = json.loads(truth_path(recording).read_text(encoding="utf-8"))
    return data


def build_truth(
    *, name: str, fmt: str, seed: int, day_index: int, recording_index: int, day: str,
    start_ns: int, duration_ns: int, tick_ns: npt.NDArray[np.int64],
    mode_log_ns: npt.NDArray[np.int64], drive: Drive, style: DayStyle, knobs: Knobs,
    counts: dict[str, int],
) -> dict[str, Any]:
    """The sidecar content. ``tick_ns`` maps sim ticks to header stamps; ``mode_log_ns``
    holds the receive time of each drive-mode message (one every 12 ticks)."""

    def at(tick: int) -> dict[str, float | int]:
        stamp = int(tick_ns[min(tick, len(tick_ns) - 1)])
        return {"ns": stamp, "s": round((stamp - start_ns) / 1e9, 6)}

    def mode_at(tick: int | None) -> dict[str, float | int] | None:
        if tick is None:  # after the end of the recording
            return None
        return at(tick) | {"log_ns": int(mode_log_ns[tick // MODE_EVERY])}

    failures = [
        {
            "side": f.side,
            "perception_turn_rad_s": round(f.turn_rad_s, 4),
            "cause": at(f.cause_tick),
            "onset": at(f.onset_tick),
            "disengage": mode_at(f.disengage_tick),
            "reengage": mode_at(f.reengage_tick),
            "reaction_s": None if f.disengage_tick is None
            else round((f.disengage_tick - f.onset_tick) / SIM_RATE_HZ, 4),
        }
        for f in drive.failures
    ]
    return {
        "version": TRUTH_VERSION,
        "recording": name,
        "format": fmt,
        "seed": seed,
        "day_index": day_index,
        "recording_index": recording_index,
        "day": day,
        "start_ns": start_ns,
        "duration_s": duration_ns / 1e9,
        "topics": {
            role: {"topic": TOPICS[role], "type": MSGTYPES[role], "rate_hz": RATES_HZ[role],
                   "count": counts[role]}
            for role in ROLES
        },
        "drive_mode": {"autonomous": 2, "manual": 1},
        "day_style": dataclasses.asdict(style),
        "knobs": dataclasses.asdict(knobs),
        "failures": failures,
        "disengagements_ns": [at(f.disengage_tick)["ns"] for f in drive.failures
                              if f.disengage_tick is not None],
        "reengagements_ns": [at(f.reengage_tick)["ns"] for f in drive.failures
                             if f.reengage_tick is not None],
        "near_misses": [
            {"start": at(n.start_tick), "end": at(n.end_tick), "side": n.side,
             "max_offset_m": round(n.max_offset_m, 4)}
            for n in drive.near_misses
        ],
        "occlusions": [
            {"start": at(o.start_tick), "end": at(o.end_tick), "kind": o.kind,
             "side": "left" if o.side > 0 else "right", "coverage": round(o.coverage, 3),
             "bearing_rad": round(o.bearing_rad, 4), "width_rad": round(o.width_rad, 4)}
            for o in drive.occlusions
        ],
    }


def write_truth(path: Path, truth: dict[str, Any]) -> None:
    path.write_text(json.dumps(truth, indent=1) + "\n", encoding="utf-8")
