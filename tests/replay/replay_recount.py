"""An independent recount of a replay from its scores.csv alone, written as plain loops
(not with paad_data.replay's array code), to check the report's counts against."""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path

S = 1_000_000_000


def read_scores(path: Path) -> dict[str, list[dict[str, str]]]:
    """The rows of scores.csv, per recording, in file order."""
    rows: dict[str, list[dict[str, str]]] = defaultdict(list)
    with path.open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            rows[row["recording"]].append(row)
    return dict(rows)


def recount(rows: list[dict[str, str]], detector: str, *, threshold: float, consecutive: int,
            window_s: float) -> dict[str, object]:
    """Alarms from the score column (checked against the alarm column), disengagements
    from the disengagement column, and the matching, for one recording."""
    alarms, run = [], 0
    for row in rows:
        score = row[f"{detector}_score"]
        if row["mode"] == "autonomous" and row["status"] == "scored" and score and \
                float(score) > threshold:
            run += 1
        else:
            run = 0
        raised = run == consecutive
        assert raised == (row[f"{detector}_alarm"] == "1"), (row["time_s"], run)
        if raised:
            alarms.append(int(row["time_ns"]))
    disengagements = [int(v) for row in rows for v in row["disengagement_ns"].split(";") if v]
    window = round(window_s * S)
    detected, leads = 0, []
    for d in disengagements:
        before = [a for a in alarms if d - window <= a <= d]
        if before:
            detected += 1
            leads.append(round((d - min(before)) / S, 3))
    false = sum(1 for a in alarms if not any(a <= d <= a + window for d in disengagements))
    return {
        "disengagements": len(disengagements), "detected": detected,
        "missed": len(disengagements) - detected, "false_detections": false,
        "alarms": len(alarms), "lead_times_s": leads, "alarms_ns": alarms,
        "disengagements_ns": disengagements,
    }
