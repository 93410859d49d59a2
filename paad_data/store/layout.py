"""Where things live in a dataset folder, and opening them read-only.

Writers live in ``paad_data.store.writer``; everything here only reads.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.config import CameraConfig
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
        if not any((dataset / n).exists() for n in (names.DATASET_META_FILE, names.SHARDS_DIR)):
            raise DatasetError(
                f"{dataset}: not a dataset (no {names.INDEX_FILE}, {names.DATASET_META_FILE} "
                f"or {names.SHARDS_DIR}/): give the folder `paad-data extract -o` wrote"
            )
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


def quiet_vlen_warning() -> None:
    """Silence zarr 3.1's UnstableSpecificationWarning for ``variable_length_bytes`` (the
    stored frames' data type, which zarr writes and reads as documented in
    docs/dataset-format.md; the warning says no other Zarr library promises to read it)."""
    import warnings

    warnings.filterwarnings("ignore", message=r"The data type \(VariableLengthBytes\(\)\)")


def open_shard(dataset: Path, shard: str) -> Any:
    """The shard's Zarr group, opened read-only, as a ``store.shard.ShardGroup``: its
    arrays raise a ``ChunkError`` (naming shard, array, chunk and rows) for a chunk that is
    missing or does not decode, where zarr alone would give fill values or its codec's
    error."""
    import zarr

    from paad_data.store.shard import ShardGroup

    quiet_vlen_warning()
    path = shard_path(dataset, shard)
    if not path.is_dir():
        raise DatasetError(f"{path}: shard named in the index is missing; rerun extraction")
    try:
        return ShardGroup(path, zarr.open_group(str(path), mode="r"))
    except Exception as err:
        raise DatasetError(f"{path}: unreadable shard: {err}") from err


def read_dataset_meta(dataset: Path) -> dict[str, Any]:
    """``dataset.json``: the format version and the writer's version."""
    path = dataset / names.DATASET_META_FILE
    if not path.is_file():
        return {}
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


def left_out(dataset: Path) -> list[str]:
    """``dataset.json``'s ``left_out``: the recordings an interrupted extract did not
    extract (none where the file is missing or unreadable: it is rewritten then)."""
    try:
        return [str(x) for x in read_dataset_meta(dataset).get(names.META_LEFT_OUT, [])]
    except (ValueError, AttributeError, TypeError):
        return []


def shard_attrs(dataset: Path, shard: str) -> dict[str, Any]:
    """The shard group's attributes, read from its ``zarr.json`` (no zarr import)."""
    path = shard_path(dataset, shard) / "zarr.json"
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        meta = {"error": str(err)}
    if not isinstance(meta, dict):
        meta = {"error": "not a JSON object"}
    attrs = meta.get("attributes")
    if meta.get("node_type") != "group" or not isinstance(attrs, dict):
        why = meta.get("error", "not a group's metadata")
        raise DatasetError(f"{path}: unreadable shard metadata ({why}); extract the "
                           "recording again with --force")
    return attrs


def read_shard_array(dataset: Path, shard: str, name: str) -> Any:
    """One whole shard array as numpy: from its chunk files where the layout is the shard
    writer's (no zarr import), else through zarr; a missing or undecodable chunk is a
    ``ChunkError``. A source shard's ``image`` comes as an object array of its stored
    files (``store.frames.decode_frames`` decodes them)."""
    import numpy as np

    from paad_data.store.chunks import ChunkFiles

    files = ChunkFiles.open(shard_path(dataset, shard) / name)
    if files is None:
        return np.asarray(open_shard(dataset, shard)[name][:])
    count = -(-files.shape[0] // files.chunk_len)
    if count == 0:
        return np.zeros(files.shape, dtype=files.dtype)
    return np.concatenate([files.read(i) for i in range(count)])


def shard_camera(group: Any) -> CameraConfig:
    """The projection camera a shard was extracted with (its stored config)."""
    stored = (group.attrs.asdict().get(names.ATTR_CONFIG) or {}).get("camera")
    return CameraConfig(**stored) if stored else CameraConfig()
