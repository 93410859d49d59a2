"""``paad-data split``: read the index, give each recording its day, write the split files.

The I/O edge around the pure parts (days, plan, assign, balance). A split folder is built
under a temporary name and renamed when complete, so it never looks whole when it is not.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.errors import DatasetError, UsageError
from paad_data.splitting.assign import counts, make_splits
from paad_data.splitting.balance import Balance
from paad_data.splitting.days import parse_tz, recording_days
from paad_data.splitting.plan import DayPlan, choose_days, fold_plans
from paad_data.store.atomic import replace_folder
from paad_data.store.layout import open_shard, read_dataset_meta, read_index, require_dataset

log = logging.getLogger(__name__)

META_FORMAT_VERSION = "format_version"  # key of dataset.json
FOLD_PREFIX = "fold-"


@dataclass(frozen=True)
class SplitRequest:
    """What ``paad-data split`` was asked for (the CLI's options)."""

    test_days: tuple[str, ...] | None = None
    test_count: int | None = None
    val_days: tuple[str, ...] = ()
    tz: str = "UTC"
    balance: Balance = Balance.PAAD
    seed: int = 0
    folds: bool = False
    name: str = names.DEFAULT_SPLIT_NAME
    splits_dir: Path | None = None  # default DATASET/splits


@dataclass(frozen=True)
class SplitResult:
    """Where the splits were written, and the summary of each (one per fold with --folds)."""

    folder: Path
    summaries: dict[str, dict[str, Any]] = field(default_factory=dict)  # subfolder -> summary


@dataclass(frozen=True)
class IndexArrays:
    """The index columns the split needs, as arrays, in (shard, row) order."""

    table: Any  # pyarrow.Table, sorted
    shard: npt.NDArray[np.str_]
    anomalous: npt.NDArray[np.bool_]
    start_ns: npt.NDArray[np.int64]


def load_index(dataset: Path) -> IndexArrays:
    """The dataset's index, refused when it comes from another dataset format version."""
    require_dataset(dataset)
    meta_path = dataset / names.DATASET_META_FILE
    meta = read_dataset_meta(dataset)
    if not meta:
        raise DatasetError(
            f"{meta_path}: missing; this is not a complete paad-data dataset: rerun "
            "`paad-data extract`"
        )
    version = meta.get(META_FORMAT_VERSION)
    if version not in names.READABLE_FORMAT_VERSIONS:
        raise DatasetError(
            f"{meta_path}: dataset format version {version!r}, this paad-data reads versions "
            f"{', '.join(map(str, names.READABLE_FORMAT_VERSIONS))}: extract the recordings "
            "again with this version"
        )
    table = read_index(dataset)
    missing = [c for c in names.INDEX_COLUMNS if c not in table.column_names]
    if missing:
        raise DatasetError(
            f"{dataset / names.INDEX_FILE}: column(s) {', '.join(missing)} missing: written by "
            "a different paad-data version; extract again"
        )
    if table.num_rows == 0:
        raise DatasetError(f"{dataset / names.INDEX_FILE}: no samples; nothing to split")
    table = table.sort_by([(names.COL_SHARD, "ascending"), (names.COL_ROW, "ascending")])
    return IndexArrays(
        table=table,
        shard=np.asarray(table[names.COL_SHARD].to_pylist(), dtype=str),
        anomalous=table[names.COL_ANOMALOUS].to_numpy(zero_copy_only=False).astype(bool),
        start_ns=table[names.COL_RECORDING_START].to_numpy(zero_copy_only=False).astype(np.int64),
    )


def shard_day_overrides(dataset: Path, shards: list[str]) -> dict[str, str]:
    """``{shard: day}`` for the recordings whose extraction config named a day.

    An override is an entry of the shard's stored ``config.days`` for its recording's name;
    the shard's ``day`` attribute alone is not taken as one, since without an override it is
    only the UTC date, which ``--tz`` must be free to recompute.
    """
    overrides: dict[str, str] = {}
    for shard in shards:
        attrs = dict(open_shard(dataset, shard).attrs)
        config_days = (attrs.get(names.ATTR_CONFIG) or {}).get("days") or {}
        recording = (attrs.get(names.ATTR_RECORDING) or {}).get("name")
        if recording in config_days:
            overrides[shard] = str(config_days[recording])
    return overrides


def shard_days(index: IndexArrays, tz_name: str, overrides: dict[str, str]) -> dict[str, str]:
    """``{shard: day}``: the override, else the date of the recording's start in ``tz``."""
    shards, first = np.unique(index.shard, return_index=True)
    return recording_days(
        shards.tolist(), index.start_ns[first].tolist(), parse_tz(tz_name), overrides
    )


def split_dataset(dataset: Path, request: SplitRequest) -> SplitResult:
    """Write the day splits of ``dataset`` as ``request`` asks; return their summaries."""
    _check_name(request.name)
    index = load_index(dataset)
    shards = sorted(set(index.shard.tolist()))
    overrides = shard_day_overrides(dataset, shards)
    by_shard = shard_days(index, request.tz, overrides)
    row_day = np.asarray([by_shard[s] for s in index.shard.tolist()], dtype=str)
    days = sorted(set(by_shard.values()))
    log.info("%d recording(s) over %d day(s): %s", len(shards), len(days), ", ".join(days))

    if request.folds:
        if request.test_days is not None or request.test_count is not None:
            raise UsageError("--folds holds out every day in turn: drop --test-days/--test-count")
        folds = fold_plans(days, val_days=request.val_days)
        plans = {f"{FOLD_PREFIX}{p.test[0]}": p for p in folds}
    else:
        plans = {
            "": choose_days(
                days,
                test_days=request.test_days,
                test_count=request.test_count,
                val_days=request.val_days,
            )
        }

    parent = request.splits_dir if request.splits_dir is not None else dataset / names.SPLITS_DIR
    final = parent / request.name
    tmp = parent / f"{names.TMP_PREFIX}{request.name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    summaries: dict[str, dict[str, Any]] = {}
    try:
        for sub, plan in plans.items():
            folder = tmp / sub if sub else tmp
            summaries[sub] = _write_plan(
                folder, dataset, index, row_day=row_day, plan=plan, request=request,
                overrides=overrides,
            )
        if request.folds:
            top = {
                "format_version": names.DATASET_FORMAT_VERSION,
                "dataset": str(dataset.resolve()),
                "folds": {sub: list(plan.test) for sub, plan in plans.items()},
            }
            _write_json(tmp / names.SPLIT_SUMMARY_FILE, top)
        replace_folder(tmp, final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return SplitResult(folder=final, summaries=summaries)


def _write_plan(
    folder: Path,
    dataset: Path,
    index: IndexArrays,
    *,
    row_day: npt.NDArray[np.str_],
    plan: DayPlan,
    request: SplitRequest,
    overrides: dict[str, str],
) -> dict[str, Any]:
    """Write one split folder's parquet files and summary.json; return the summary."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder.mkdir(parents=True, exist_ok=True)
    selections = make_splits(
        row_day, index.shard, index.anomalous, plan, mode=request.balance, seed=request.seed
    )
    day_col = index.table.schema.get_field_index(names.COL_DAY)
    summary_splits: dict[str, Any] = {}
    warnings: list[str] = []
    for split, sel in selections.items():
        members = np.flatnonzero(np.isin(row_day, list(plan.splits()[split])))
        before = counts(
            row_day[members], index.shard[members], index.anomalous[members],
            np.zeros(len(members), bool),
        )
        rows = sel.rows
        after = counts(row_day[rows], index.shard[rows], index.anomalous[rows], sel.flip)
        if before["anomalous"] == 0:
            msg = f"{split} split ({', '.join(plan.splits()[split])}) has no anomalous datapoint"
            log.warning(msg)
            warnings.append(msg)
        table = index.table.take(pa.array(sel.rows))
        table = table.set_column(
            day_col, names.COL_DAY, pa.array(row_day[sel.rows].tolist(), pa.string())
        )
        table = table.append_column(names.COL_FLIP, pa.array(sel.flip, pa.bool_()))
        table = table.append_column(names.COL_WEIGHT, pa.array(sel.weight, pa.float32()))
        pq.write_table(table, folder / f"{split}.parquet")
        summary_splits[split] = {
            "days": list(plan.splits()[split]),
            "normal_keep_every": sel.k,
            "before": before,
            "after": after,
        }
    summary = {
        "format_version": names.DATASET_FORMAT_VERSION,
        "dataset": str(dataset.resolve()),
        "index_rows": int(index.table.num_rows),
        "tz": request.tz,
        "balance": str(request.balance),
        "seed": request.seed,
        "splits": summary_splits,
        "warnings": warnings,
        "day_overrides": dict(sorted(overrides.items())),
    }
    _write_json(folder / names.SPLIT_SUMMARY_FILE, summary)
    return summary


def _write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")


def _check_name(name: str) -> None:
    if not name or "/" in name or "\\" in name or name.startswith((".", names.TMP_PREFIX)):
        raise UsageError(
            f"--name {name!r}: use a plain folder name such as {names.DEFAULT_SPLIT_NAME}"
        )
