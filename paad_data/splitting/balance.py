"""Class balance of the training split (REFERENCE.md): under-sample normals, mirror anomalies.

Pure: takes the split's rows as arrays and returns which rows are used, mirrored or not, and
with what loss weight. No files, clocks or global random state.
"""

from __future__ import annotations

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


def reference_k(n_normal: int, n_anomalous: int) -> int:
    """The reference loader's keep period as it computes it: round(normals / (2 x
    anomalous)) - 1, with Python's ``round``. It is 0 or less when there are fewer than
    about three normals per anomaly: the reference then divides by zero (at 0), or keeps
    every normal (below 0, where Python's ``count % k`` is always 0)."""
    return round(n_normal / (2 * n_anomalous)) - 1


def paad_k(n_normal: int, n_anomalous: int) -> int:
    """The keep period used: the reference's k, or 1 (every normal) where the reference's k
    is 0 or less or there is no anomaly."""
    if n_anomalous <= 0:
        return 1
    return max(1, reference_k(n_normal, n_anomalous))


def balance(
    recording: npt.NDArray[np.str_] | npt.NDArray[np.object_],  # noqa: ARG001
    anomalous: npt.NDArray[np.bool_],
    mode: Balance,
    seed: int = 0,  # noqa: ARG001
) -> Selection:
    """Balance one training split whose rows are given in sample order.

    ``paad``, as the reference loader does it: each anomalous row twice (as is, then
    mirrored) and the normal rows 0, k, 2k, ... of the split's normals in row order, with
    k = round(normals / (2 x anomalous)) - 1 (``paad_k``). The reference has no seed and counts
    across recordings: ``recording`` and ``seed`` change nothing (the callers pass them).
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
        elif n_anom:  # no anomalous one: splitting.run warns of that, naming the days
            log.warning("training split holds only one class: weights left at 1")
        return sel
    if n_anom == 0:  # splitting.run warns of it, naming the days
        log.debug("training split has no anomalous datapoint: normals kept, nothing mirrored")
        return untouched(n)
    k = paad_k(n_norm, n_anom)
    if reference_k(n_norm, n_anom) < 1:
        log.warning("training split: %d normal and %d anomalous datapoints give the reference's "
                    "k = round(%d / %d) - 1 = %d; every normal is kept (k = 1)", n_norm, n_anom,
                    n_norm, 2 * n_anom, reference_k(n_norm, n_anom))
    # The reference counts the normals as it reads the rows and keeps those whose count so
    # far is a multiple of k: normals 0, k, 2k, ... of the split, in row order.
    keep = anomalous.copy()
    keep[np.flatnonzero(~anomalous)[::k]] = True
    kept = np.flatnonzero(keep)
    mirrors = np.flatnonzero(anomalous)
    rows = np.concatenate([kept, mirrors]).astype(np.int64)
    flip = np.concatenate([np.zeros(len(kept), bool), np.ones(len(mirrors), bool)])
    order = np.lexsort((flip, rows))  # sample order, each mirror right after its original
    return Selection(
        rows=rows[order], flip=flip[order], weight=np.ones(len(rows), np.float32), k=k
    )
