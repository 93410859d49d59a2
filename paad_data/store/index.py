"""The dataset index: one row per sample of every complete shard, written last.

Also ``dataset.json``. Both are written to a temporary file and renamed into place, so a
reader sees the old file or the new one, never half of one.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import paad_data
from paad_data import names
from paad_data.errors import DatasetError
from paad_data.health.report import sample_flags
from paad_data.store import layout
from paad_data.store.atomic import replace_file


def complete_shards(dataset: Path) -> list[str]:
    """Names of the finished shards (temporary folders of running or killed writes left out)."""
    folder = layout.shards_dir(dataset)
    if not folder.is_dir():
        return []
    return sorted(
        p.name[: -len(names.SHARD_SUFFIX)]
        for p in folder.iterdir()
        if p.name.endswith(names.SHARD_SUFFIX)
        and not p.name.startswith(names.TMP_PREFIX)
        and (p / "zarr.json").is_file()
    )


def shard_rows(dataset: Path, shard: str) -> dict[str, Any]:
    """The index columns of one shard, as numpy arrays and lists."""
    attrs = layout.shard_attrs(dataset, shard)
    stamps = np.asarray(layout.read_shard_array(dataset, shard, names.ARR_STAMP), dtype=np.int64)
    labels = np.asarray(layout.read_shard_array(dataset, shard, names.ARR_LABEL), dtype=np.uint8)
    n = len(stamps)
    if n != attrs.get(names.ATTR_N_SAMPLES) or len(labels) != n:
        raise DatasetError(
            f"{layout.shard_path(dataset, shard)}: {n} stamps, {len(labels)} labels, "
            f"attributes say {attrs.get(names.ATTR_N_SAMPLES)}; extract it again with --force"
        )
    anomalous = labels.any(axis=1)
    first = np.where(anomalous, labels.argmax(axis=1), -1).astype(np.int8)
    return {
        names.COL_SHARD: [shard] * n,
        names.COL_ROW: np.arange(n, dtype=np.int64),
        names.COL_STAMP: stamps,
        names.COL_RECORDING: [attrs[names.ATTR_RECORDING]["name"]] * n,
        names.COL_DAY: [attrs[names.ATTR_DAY]] * n,
        names.COL_ANOMALOUS: anomalous,
        names.COL_FIRST_FAILURE: first,
        names.COL_RECORDING_START: np.full(n, attrs[names.ATTR_START_NS], dtype=np.int64),
        names.COL_HEALTH: sample_flags(stamps, attrs.get(names.ATTR_HEALTH)),
    }


def index_schema() -> Any:
    import pyarrow as pa

    return pa.schema([
        (names.COL_SHARD, pa.string()), (names.COL_ROW, pa.int64()),
        (names.COL_STAMP, pa.int64()), (names.COL_RECORDING, pa.string()),
        (names.COL_DAY, pa.string()), (names.COL_ANOMALOUS, pa.bool_()),
        (names.COL_FIRST_FAILURE, pa.int8()), (names.COL_RECORDING_START, pa.int64()),
        (names.COL_HEALTH, pa.string()),
    ])


def build_index(dataset: Path) -> Any:
    """The index of every complete shard, sorted by shard then row, as a pyarrow Table."""
    import pyarrow as pa

    schema = index_schema()
    tables = [
        pa.table(shard_rows(dataset, shard), schema=schema) for shard in complete_shards(dataset)
    ]
    if not tables:
        return schema.empty_table()
    return pa.concat_tables(tables)


def dataset_image_kind(dataset: Path) -> str:
    """``"source"`` or ``"raw"`` when every complete shard stores its frames that way
    (read from each ``image/zarr.json``; ``"source"`` for an empty dataset), else
    ``"mixed"``."""
    kinds = set()
    for shard in complete_shards(dataset):
        meta_file = layout.shard_path(dataset, shard) / names.ARR_IMAGE / "zarr.json"
        try:
            data_type = json.loads(meta_file.read_text()).get("data_type")
        except (OSError, ValueError, AttributeError):
            continue
        kinds.add("raw" if data_type == "uint8" else "source")
    if not kinds:
        return "source"
    return kinds.pop() if len(kinds) == 1 else "mixed"


def write_index(dataset: Path, left_out: Sequence[str] | None = None) -> int:
    """Rebuild ``index.parquet`` and ``dataset.json`` from the shards; returns the row count.

    ``left_out``: the recordings an interrupted extract was given but did not extract,
    recorded in dataset.json so that the dataset does not pass for complete (``[]``: none;
    None: as dataset.json said)."""
    import pyarrow.parquet as pq

    if left_out is None:
        left_out = layout.left_out(dataset)
    table = build_index(dataset)
    replace_file(layout.index_path(dataset), lambda p: pq.write_table(table, p))
    meta: dict[str, object] = {
        "format_version": names.DATASET_FORMAT_VERSION,
        "paad_data_version": paad_data.__version__,
        names.META_IMAGE: dataset_image_kind(dataset),
    }
    if left_out:
        meta[names.META_LEFT_OUT] = sorted(map(str, left_out))
    text = json.dumps(meta, indent=2, sort_keys=True) + "\n"
    replace_file(
        dataset / names.DATASET_META_FILE, lambda p: p.write_text(text, encoding="utf-8")
    )
    return int(table.num_rows)
