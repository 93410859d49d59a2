"""Class balance of the training split (REFERENCE.md): under-sample normals, mirror anomalies.

Pure: takes the split's rows as arrays and returns which rows are used, mirrored or not, and
with what loss weight. No files, clocks or global random state.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

log = logging.getLogger(__name__)


class Balance(StrEnum):
    """How the training split is balanced."""

    PAAD = "paad"  # every anomaly plus its mirror; every k-th normal
    NONE = "none"  # every row once, weight 1
    WEIGHTS = "weights"  # every row once, weights so both classes carry equal total weight


@dataclass(frozen=True)
class Selection:
    """The uses of a split's rows: ``rows`` index the input arrays, one entry per use."""

    rows: npt.NDArray[np.int64]
    flip: npt.NDArray[np.bool_]
    weight: npt.NDArray[np.float32]
    k: int = 1  # normals kept every k-th (1: all)


def untouched(n_rows: int) -> Selection:
    """Every row once, not mirrored, weight 1: the test and val splits."""
    return Selection(
        rows=np.arange(n_rows, dtype=np.int64),
        flip=np.zeros(n_rows, dtype=bool),
        weight=np.ones(n_rows, dtype=np.float32),
    )


def paad_k(n_normal: int, n_anomalous: int) -> int:
    """The normal keep period k = round(normals / (2 x anomalous)), at least 1."""
    if n_anomalous <= 0:
        return 1
    return max(1, round(n_normal / (2 * n_anomalous)))


def recording_offset(recording: str, seed: int, k: int) -> int:
    """Where a recording's every-k-th normal starts: fixed by the seed and the recording's
    name alone, so a recording keeps the same normals whichever days share its split."""
    if k <= 1:
        return 0
    digest = hashlib.sha256(f"{seed}\0{recording}".encode()).digest()
    return int.from_bytes(digest[:8], "big") % k


def balance(
    recording: npt.NDArray[np.str_] | npt.NDArray[np.object_],
    anomalous: npt.NDArray[np.bool_],
    mode: Balance,
    seed: int = 0,
) -> Selection:
    """Balance one training split whose rows are given in sample order within each recording.

    ``paad``: each anomalous row twice (as is, then mirrored) and, per recording, the normal
    rows at positions offset, offset + k, ... of that recording's normals.
    """
    anomalous = np.asarray(anomalous, dtype=bool)
    n = len(anomalous)
    n_anom = int(anomalous.sum())
    n_norm = n - n_anom
    if mode is Balance.NONE:
        return untouched(n)
    if mode is Balance.WEIGHTS:
        sel = untouched(n)
        if n_anom and n_norm:
            # Each class carries half of the total weight n; the mean weight stays 1.
            sel.weight[anomalous] = n / (2.0 * n_anom)
            sel.weight[~anomalous] = n / (2.0 * n_norm)
        else:
            log.warning("training split holds only one class: weights left at 1")
        return sel
    if n_anom == 0:
        log.warning("training split has no anomalous datapoint: normals kept, nothing mirrored")
        return untouched(n)
    k = paad_k(n_norm, n_anom)
    keep = anomalous.copy()
    recs = np.asarray(recording).astype(str)
    for name in np.unique(recs[~anomalous]).tolist():
        normals = np.flatnonzero((recs == name) & ~anomalous)
        keep[normals[recording_offset(name, seed, k) :: k]] = True
    kept = np.flatnonzero(keep)
    mirrors = np.flatnonzero(anomalous)
    rows = np.concatenate([kept, mirrors]).astype(np.int64)
    flip = np.concatenate([np.zeros(len(kept), bool), np.ones(len(mirrors), bool)])
    order = np.lexsort((flip, rows))  # sample order, each mirror right after its original
    return Selection(
        rows=rows[order], flip=flip[order], weight=np.ones(len(rows), np.float32), k=k
    )
