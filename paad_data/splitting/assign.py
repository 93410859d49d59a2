"""Rows to splits by day, then the training split balanced; and the counts the summary reports.

Pure: arrays in, arrays and dicts out.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.splitting.balance import Balance, Selection, balance, untouched
from paad_data.splitting.plan import DayPlan

_Str = npt.NDArray[np.str_] | npt.NDArray[np.object_]


def make_splits(
    row_day: _Str,
    recording: _Str,
    anomalous: npt.NDArray[np.bool_],
    plan: DayPlan,
    *,
    mode: Balance,
    seed: int = 0,
) -> dict[str, Selection]:
    """``{split: Selection}`` whose rows index the input arrays.

    Only the training split is balanced; test and val keep every row of their days once.
    """
    days = np.asarray(row_day).astype(str)
    recs = np.asarray(recording).astype(str)
    anomalous = np.asarray(anomalous, dtype=bool)
    out: dict[str, Selection] = {}
    for split, split_days in plan.splits().items():
        members = np.flatnonzero(np.isin(days, list(split_days)))
        if split == names.SPLIT_TRAIN:
            local = balance(recs[members], anomalous[members], mode, seed)
        else:
            local = untouched(len(members))
        out[split] = Selection(
            rows=members[local.rows], flip=local.flip, weight=local.weight, k=local.k
        )
    return out


def counts(
    day: _Str, recording: _Str, anomalous: npt.NDArray[np.bool_], flip: npt.NDArray[np.bool_]
) -> dict[str, Any]:
    """Recordings, datapoints (one per use), anomalous and mirrored datapoints: in total and
    per day, as ``{"recordings", "datapoints", "anomalous", "mirrored", "days": {day: ...}}``."""
    day = np.asarray(day).astype(str)
    recording = np.asarray(recording).astype(str)
    anomalous = np.asarray(anomalous, dtype=bool)
    flip = np.asarray(flip, dtype=bool)

    def one(mask: npt.NDArray[np.bool_]) -> dict[str, int]:
        return {
            "recordings": len(np.unique(recording[mask])),
            "datapoints": int(mask.sum()),
            "anomalous": int((anomalous & mask).sum()),
            "mirrored": int((flip & mask).sum()),
        }

    total: dict[str, Any] = one(np.ones(len(day), dtype=bool))
    total["days"] = {d: one(day == d) for d in np.unique(day).tolist()}
    return total
