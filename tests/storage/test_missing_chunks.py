"""A chunk missing from a dataset on object storage (memory://: in this process): committed
without it, `validate URL` lists it and the Python API names it; deleted from under its
manifest, every reader's pull names the object."""

from __future__ import annotations

import json
import uuid
from typing import Any

import fsspec
import pytest

import paad_data
from paad_data import names
from paad_data.errors import ChunkError, DatasetError


def _dataset(recordings: list[Any]) -> tuple[str, str, str]:
    """A dataset URL, one shard's name and its manifest's key (27 samples: one chunk)."""
    url = f"memory://paad-{uuid.uuid4().hex[:8]}/ds"
    paad_data.extract([recordings[0]], url, workers=1)
    fs = fsspec.filesystem("memory")
    key = next(k for k in fs.find(url) if k.endswith(names.MANIFEST_SUFFIX))
    shard = key.rsplit("/", 1)[1][: -len(names.MANIFEST_SUFFIX)]
    return url, shard, key


def test_a_chunk_committed_missing_is_listed_and_named(recordings, cli, tmp_path) -> None:
    url, shard, key = _dataset(recordings)
    fs = fsspec.filesystem("memory")
    fs.rm(f"{url}/{names.SHARDS_DIR}/{shard}{names.SHARD_SUFFIX}/label/c/0/0")
    manifest = json.loads(fs.cat(key))
    del manifest["files"]["label/c/0/0"]  # committed so: the manifest never listed it
    fs.pipe(key, json.dumps(manifest).encode())
    got = cli("validate", url)
    assert got.code == 10
    assert (f"problem: {url}/{names.SHARDS_DIR}/{shard}{names.SHARD_SUFFIX}/label: no chunk "
            "file for chunk(s) 0 (rows 0-26)") in got.err
    assert "/tmp" not in got.err and "paad-remote" not in got.err  # the URL, not the copy
    ds = paad_data.open_dataset(url, cache=tmp_path / "cache")
    with pytest.raises(ChunkError, match=rf"{shard}.zarr: array label: chunk 0 \(rows 0-26\)"):
        ds[0]


def test_a_chunk_deleted_under_its_manifest_names_the_object(recordings, cli) -> None:
    url, shard, _ = _dataset(recordings)
    fs = fsspec.filesystem("memory")
    chunk = f"{url}/{names.SHARDS_DIR}/{shard}{names.SHARD_SUFFIX}/lidar/c/0/0"
    fs.rm(chunk)
    got = cli("validate", url)
    assert got.code == DatasetError.exit_code
    assert got.error_line() == (
        f"paad-data: error: {chunk}: in its shard's manifest but not in the store (a chunk "
        "deleted?); rerun `paad-data extract --force` for this recording")
