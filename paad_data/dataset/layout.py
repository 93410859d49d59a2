"""Where things live in a dataset folder, and opening them read-only.

Writers live in ``paad_data.dataset.writer``; everything here only reads.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.errors import DatasetError


def shards_dir(dataset: Path) -> Path:
    return dataset / names.SHARDS_DIR


def shard_path(dataset: Path, shard: str) -> Path:
    return shards_dir(dataset) / f"{shard}{names.SHARD_SUFFIX}"


def index_path(dataset: Path) -> Path:
    return dataset / names.INDEX_FILE


def split_dir(dataset: Path, name: str = names.DEFAULT_SPLIT_NAME) -> Path:
    return dataset / names.SPLITS_DIR / name


def require_dataset(dataset: Path) -> None:
    """Raise a clear error unless ``dataset`` holds a complete dataset (index written)."""
    if not dataset.is_dir():
        raise DatasetError(
            f"{dataset}: no dataset folder here; run `paad-data extract RECORDING -o {dataset}`"
        )
    if not index_path(dataset).is_file():
        raise DatasetError(
            f"{dataset}: no {names.INDEX_FILE}; the extraction did not finish: "
            "rerun `paad-data extract`"
        )


def read_index(dataset: Path) -> Any:
    """The dataset's index as a ``pyarrow.Table`` (one row per sample)."""
    import pyarrow.parquet as pq

    require_dataset(dataset)
    try:
        return pq.read_table(index_path(dataset))
    except Exception as err:  # pyarrow raises several unrelated types for damaged files
        raise DatasetError(f"{index_path(dataset)}: unreadable index: {err}") from err


def open_shard(dataset: Path, shard: str) -> Any:
    """The shard's Zarr group, opened read-only."""
    import zarr

    path = shard_path(dataset, shard)
    if not path.is_dir():
        raise DatasetError(f"{path}: shard named in the index is missing; rerun extraction")
    try:
        return zarr.open_group(str(path), mode="r")
    except Exception as err:
        raise DatasetError(f"{path}: unreadable shard: {err}") from err


def read_dataset_meta(dataset: Path) -> dict[str, Any]:
    """``dataset.json``: the format version and the writer's version."""
    path = dataset / names.DATASET_META_FILE
    if not path.is_file():
        return {}
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data
