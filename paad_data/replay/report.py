"""A replay's settings, its scoring of each recording (model and LiDAR baseline), and its
outputs: ``scores.csv`` (one row per step) and the ``report.json`` counts."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data.align import SELECT_RULES
from paad_data.errors import UsageError
from paad_data.replay.alarms import Matching, anomaly_scores, match_alarms, raise_alarms
from paad_data.replay.baseline import LidarBaseline, baseline_scores
from paad_data.replay.stream import MODE_NAMES, STATUSES, Timing, Trace

_NS = 1_000_000_000
MODEL = "paad"  # the detector names in scores.csv and report.json
LIDAR = "lidar"
BASELINES = (LIDAR,)


@dataclass(frozen=True)
class ReplaySettings:
    """What ``paad-data replay`` was asked for (REFERENCE.md's real-time test defaults)."""

    rate_hz: float = 10.0
    gamma: float = 0.95
    threshold: float = 0.5
    consecutive: int = 3
    window_s: float = 5.0
    realtime: bool = False
    baseline: str | None = None  # "lidar" or None
    lidar: LidarBaseline = field(default_factory=LidarBaseline)
    batch_size: int = 32
    select: str | None = None  # the selection rule; None: that of the model's dataset

    def check(self) -> None:
        """Raise UsageError naming the first option value that cannot be used."""
        problems = [
            (not self.rate_hz > 0 or not math.isfinite(self.rate_hz), f"--rate-hz {self.rate_hz}",
             "give a rate above 0"),
            (not 0 < self.gamma <= 1, f"--gamma {self.gamma}", "give a discount in (0, 1]"),
            (not 0 <= self.threshold <= 1, f"--threshold {self.threshold}",
             "give a score threshold in [0, 1]"),
            (self.consecutive < 1, f"--consecutive {self.consecutive}", "give at least 1"),
            (not self.window_s >= 0 or not math.isfinite(self.window_s),
             f"--window-s {self.window_s}", "give a window of 0 s or more"),
            (self.baseline not in (None, *BASELINES), f"--baseline {self.baseline}",
             f"use one of {', '.join(BASELINES)}"),
            (self.batch_size < 1, f"batch size {self.batch_size}", "give at least 1"),
            (self.select not in (None, *SELECT_RULES), f"--select {self.select}",
             f"use one of {', '.join(SELECT_RULES)}"),
        ]
        for bad, what, fix in problems:
            if bad:
                raise UsageError(f"{what}: {fix}")

    @property
    def window_ns(self) -> int:
        return round(self.window_s * _NS)


@dataclass(frozen=True)
class Detection:
    """One detector on one recording: its score per step, its alarms, their matching."""

    scores: npt.NDArray[np.float64]
    alarms: npt.NDArray[np.bool_]
    matching: Matching

    def counts(self) -> dict[str, Any]:
        m = self.matching
        return {
            "disengagements": m.n_disengagements, "detected": m.n_detected,
            "missed": m.n_missed, "false_detections": m.n_false,
            "detected_minus_false": m.n_detected - m.n_false, "alarms": len(m.alarms_ns),
            "lead_times_s": [round(int(v) / _NS, 3) for v in m.lead_ns[m.detected]],
        }


@dataclass(frozen=True)
class RecordingResult:
    trace: Trace
    detections: dict[str, Detection]


def score_trace(trace: Trace, settings: ReplaySettings) -> RecordingResult:
    """The model's detections on one recording, and the baseline's when asked for."""
    armed = trace.autonomous & trace.scored
    scores = {MODEL: anomaly_scores(trace.probabilities, settings.gamma)}
    if settings.baseline == LIDAR:
        scores[LIDAR] = baseline_scores(trace.blocked, settings.lidar)
    out = {}
    for name, s in scores.items():
        alarms = raise_alarms(s, armed, settings.threshold, settings.consecutive)
        out[name] = Detection(s, alarms, match_alarms(trace.tick_ns[alarms],
                                                      trace.disengagements_ns, settings.window_ns))
    return RecordingResult(trace, out)


def scores_header(horizon: int, detectors: Sequence[str]) -> list[str]:
    """The scores.csv columns: per step its recording, time, mode and status, the model's
    T probabilities, each detector's score and alarm (0/1), the LiDAR baseline's blocked
    fraction, and the times of the disengagements this step was the first to see."""
    cols = ["recording", "time_ns", "time_s", "mode", "status"]
    cols += [f"p{k}" for k in range(horizon)]
    for name in detectors:
        cols += [f"{name}_score", f"{name}_alarm"]
    if LIDAR in detectors:
        cols.append("lidar_blocked")
    return [*cols, "disengagement_ns"]


def _num(value: float) -> str:
    return "" if math.isnan(value) else repr(float(value))


def _prob(value: float) -> str:
    return "" if math.isnan(value) else f"{value:.9g}"  # float32 round-trips in 9 digits


def write_scores(path: Path, results: Sequence[RecordingResult]) -> Path:
    """Write scores.csv (through a temporary name: no half-written file)."""
    horizon = max((r.trace.probabilities.shape[1] for r in results), default=0)
    detectors = list(results[0].detections) if results else [MODEL]
    tmp = path.with_name(f".tmp-{path.name}")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(scores_header(horizon, detectors))
        for result in results:
            _write_rows(writer, result, detectors)
    tmp.replace(path)
    return path


def _write_rows(writer: Any, result: RecordingResult, detectors: list[str]) -> None:
    t = result.trace
    seen: dict[int, list[str]] = {}
    for row, stamp in zip(t.disengagement_row.tolist(), t.disengagements_ns.tolist(),
                          strict=True):
        seen.setdefault(row, []).append(str(stamp))
    for i, tick in enumerate(t.tick_ns.tolist()):
        cells = [t.name, str(tick), f"{(tick - t.start_ns) / _NS:.3f}",
                 MODE_NAMES[int(t.mode[i])], STATUSES[int(t.status[i])]]
        cells += [_prob(float(p)) for p in t.probabilities[i]]
        for name in detectors:
            d = result.detections[name]
            cells += [_num(float(d.scores[i])), str(int(d.alarms[i]))]
        if LIDAR in detectors:
            cells.append(_num(float(t.blocked[i])))
        cells.append(";".join(seen.get(i, [])))
        writer.writerow(cells)


def _timing(timing: Timing) -> dict[str, Any]:
    data: dict[str, Any] = {k: round(v, 4) if isinstance(v, float) else v
                            for k, v in asdict(timing).items()}
    data["per_step_ms"] = {k: round(v, 3) for k, v in timing.per_step_ms().items()}
    return data


def report_dict(results: Sequence[RecordingResult], settings: ReplaySettings,
                checkpoint: Path | None, total_timing: Timing) -> dict[str, Any]:
    """The report.json content: settings, per recording and total counts, timing."""
    detectors = list(results[0].detections) if results else [MODEL]
    recordings = []
    for r in results:
        t = r.trace
        recordings.append({
            "name": t.name, "path": str(t.path), "start_ns": t.start_ns,
            "duration_s": round((t.end_ns - t.start_ns) / _NS, 3), "steps": len(t.tick_ns),
            "autonomous_steps": int(t.autonomous.sum()), "scored_steps": int(t.scored.sum()),
            "status_counts": {s: int((t.status == i).sum()) for i, s in enumerate(STATUSES)},
            "disengagements_ns": t.disengagements_ns.tolist(),
            "warnings": list(t.warnings),
            "detectors": {name: r.detections[name].counts()
                          | {"alarms_ns": r.trace.tick_ns[r.detections[name].alarms].tolist()}
                          for name in detectors},
            "timing": _timing(t.timing),
        })
    total = {}
    for name in detectors:
        per = [rec["detectors"][name] for rec in recordings]
        total[name] = {key: sum(p[key] for p in per) for key in
                       ("disengagements", "detected", "missed", "false_detections",
                        "detected_minus_false", "alarms")}
        total[name]["lead_times_s"] = [v for p in per for v in p["lead_times_s"]]
    settings_dict = asdict(settings)
    return {
        "checkpoint": None if checkpoint is None else str(checkpoint),
        "settings": settings_dict,
        "detectors": detectors,
        "recordings": recordings,
        "total": total,
        "timing": _timing(total_timing),
    }


def write_report(path: Path, report: dict[str, Any]) -> Path:
    tmp = path.with_name(f".tmp-{path.name}")
    tmp.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path
