"""The checked read path of shard arrays (``store.shard``): what zarr gives for every
selection the readers use, and a ChunkError naming shard, array, chunk and rows where a
chunk is missing (zarr would give its fill value) or does not decode (zarr would raise
its codec's error, or read a Blosc frame cut short without a word)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zarr
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data.errors import ChunkError
from paad_data.store.shard import ShardArray, ShardGroup
from paad_data.store.writer import VLEN_BYTES, ArraySpec, ShardWriter

SPECS = [ArraySpec("lidar", (5,), "float32"), ArraySpec("label", (3,), "uint8"),
         ArraySpec("stamp_ns", (), "int64"), ArraySpec("image", (), VLEN_BYTES),
         ArraySpec("path_image", (2, 3), "uint8")]


def _writer_shard(folder: Path, n: int = 10, chunk: int = 4) -> dict[str, np.ndarray]:
    """A shard in the writer's layout (read from its chunk files)."""
    rng = np.random.default_rng(n)
    data: dict[str, np.ndarray] = {
        "lidar": rng.normal(0, 3, (n, 5)).astype(np.float32),
        "label": np.zeros((n, 3), np.uint8),  # all fill values: zarr would not store them
        "stamp_ns": np.arange(n, dtype=np.int64) * 7,
        "image": np.array([bytes([i]) * (i + 1) for i in range(n)], dtype=object),
        "path_image": rng.integers(0, 256, (n, 2, 3), dtype=np.uint8),
    }
    writer = ShardWriter(folder, SPECS, chunk, "blosc-lz4")
    for i in range(n):
        writer.append({k: (bytes(v[i]) if k == "image" else v[i]) for k, v in data.items()})
    writer.close({})
    return data


def _zarr_shard(folder: Path, n: int = 10, chunk: int = 4) -> dict[str, np.ndarray]:
    """A shard written by zarr with its default codecs (zstd): read through zarr."""
    data = {"lidar": np.arange(n * 5, dtype=np.float32).reshape(n, 5),
            "label": np.zeros((n, 3), np.uint8)}
    group = zarr.open_group(str(folder), mode="w", zarr_format=3)
    for name, value in data.items():
        group.create_array(name, shape=value.shape, dtype=value.dtype,
                           chunks=(chunk, *value.shape[1:]),
                           config={"write_empty_chunks": True})[...] = value
    return data


def _open(folder: Path) -> ShardGroup:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ShardGroup(folder, zarr.open_group(str(folder), mode="r"))


# zarr takes no negative steps (numpy's are tested below).
SELECTIONS: list[Any] = [0, 3, 4, 9, -1, -10, np.int64(5), slice(None), slice(2, 7),
                         slice(4, 8), slice(3, 4), slice(7, 2), slice(None, None, 3),
                         slice(-3, None), slice(-30, 30), ...,
                         (5, 1), (slice(1, 6), 0), (slice(None), slice(1, 3)), (..., 0),
                         [1, 8, 2], np.array([9, 0])]


@pytest.mark.parametrize("layout", ["writer", "zarr"])
def test_every_selection_reads_as_zarr_reads_it(tmp_path: Path, layout: str) -> None:
    folder = tmp_path / "s.zarr"
    data = (_writer_shard if layout == "writer" else _zarr_shard)(folder)
    group = _open(folder)
    plain = zarr.open_group(str(folder), mode="r")
    for name in data:
        array = group[name]
        assert isinstance(array, ShardArray)
        assert (array._chunk_files() is not None) == (layout == "writer")
        for sel in SELECTIONS:
            if name in ("stamp_ns", "image") and isinstance(sel, tuple):
                continue  # one-dimensional
            # zarr gives a numpy int's element of bytes as dtype S, a Python int's as object
            want = plain[name][int(sel) if isinstance(sel, np.integer) else sel]
            got = array[sel]
            assert isinstance(got, np.ndarray) and got.shape == want.shape, (name, sel)
            assert got.dtype == want.dtype, (name, sel)
            np.testing.assert_array_equal(got, want, err_msg=f"{name}[{sel!r}]")
        np.testing.assert_array_equal(np.asarray(array), data[name])
    got = group["stamp_ns"][4] if layout == "writer" else group["lidar"][4, 2]
    assert got.shape == () and int(got) == (28 if layout == "writer" else 22)


@pytest.fixture(scope="module")
def lidar(tmp_path_factory: pytest.TempPathFactory) -> tuple[ShardArray, np.ndarray]:
    folder = tmp_path_factory.mktemp("shared") / "s.zarr"
    data = _writer_shard(folder, n=11, chunk=3)["lidar"]
    return _open(folder)["lidar"], data


@settings(max_examples=60, deadline=None)
@given(start=st.integers(-13, 13) | st.none(), stop=st.integers(-13, 13) | st.none(),
       step=st.integers(-5, 5).filter(bool) | st.none())
def test_any_slice_reads_as_numpy_slices(lidar: tuple[ShardArray, np.ndarray],
                                         start: int | None, stop: int | None,
                                         step: int | None) -> None:
    array, data = lidar
    np.testing.assert_array_equal(array[start:stop:step], data[start:stop:step])
    np.testing.assert_array_equal(array[start:stop:step, 1:3], data[start:stop:step, 1:3])


def test_a_row_out_of_range_is_an_index_error(tmp_path: Path) -> None:
    _writer_shard(tmp_path / "s.zarr")
    with pytest.raises(IndexError, match="row 10 of 10"):
        _open(tmp_path / "s.zarr")["label"][10]


@pytest.mark.parametrize("layout", ["writer", "zarr"])
def test_a_missing_chunk_is_named_not_read_as_the_fill_value(tmp_path: Path, layout: str
                                                            ) -> None:
    folder = tmp_path / "s.zarr"
    (_writer_shard if layout == "writer" else _zarr_shard)(folder)
    (folder / "label" / "c" / "1" / "0").unlink()
    plain = zarr.open_group(str(folder), mode="r")["label"]
    assert (plain[4:8] == 0).all()  # what zarr gives: the fill value, without a word
    label = _open(folder)["label"]
    np.testing.assert_array_equal(label[0:4], np.zeros((4, 3), np.uint8))
    np.testing.assert_array_equal(label[8], np.zeros(3, np.uint8))
    for sel in (5, slice(None), slice(2, 5), ..., [0, 6]):
        with pytest.raises(ChunkError, match=rf"{folder}: array label: chunk 1 \(rows 4-7\): "
                           r"no chunk file label/c/1/0 \(zarr would read its rows as the "
                           "fill value\\)") as caught:
            label[sel]
        assert caught.value.missing and caught.value.rows == (4, 8)


def test_the_zarr_path_lists_the_store_once_per_array(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    from paad_data.store import shard

    folder = tmp_path / "s.zarr"
    _zarr_shard(folder, n=40)
    calls = []
    real = shard._list_keys
    monkeypatch.setattr(shard, "_list_keys", lambda a: calls.append(a) or real(a))
    group = _open(folder)
    for row in range(40):
        group["label"][row]
        group["lidar"][row]
    assert len(calls) == 2


def test_the_zarr_path_lists_keys_through_any_store(tmp_path: Path) -> None:
    """The keys come from the array's own store: here zarr's in-memory one."""
    store = zarr.storage.MemoryStore()
    group = zarr.open_group(store, mode="w", zarr_format=3)
    group.create_array("label", shape=(10, 3), chunks=(4, 3), dtype="uint8",
                       config={"write_empty_chunks": True})[...] = 1
    zarr.core.sync.sync(store.delete("label/c/2/0"))
    label = ShardGroup(Path("mem.zarr"), group)["label"]
    assert label[3].tolist() == [1, 1, 1]
    with pytest.raises(ChunkError, match=r"array label: chunk 2 \(rows 8-9\): no chunk file"):
        label[9]


@pytest.mark.parametrize("layout", ["writer", "zarr"])
@pytest.mark.parametrize("damage", ["cut", "short", "empty"])
def test_an_undecodable_chunk_is_named(tmp_path: Path, layout: str, damage: str) -> None:
    folder = tmp_path / "s.zarr"
    (_writer_shard if layout == "writer" else _zarr_shard)(folder)
    chunk = folder / "lidar" / "c" / "2" / "0"
    payload = chunk.read_bytes()
    chunk.write_bytes({"cut": payload[:-1], "short": payload[:10], "empty": b""}[damage])
    if layout == "writer" and damage == "cut":  # Blosc itself reads it, wrong, silently
        plain = zarr.open_group(str(folder), mode="r")["lidar"]
        assert plain[8:].shape == (2, 5)
    lidar = _open(folder)["lidar"]
    assert lidar[7].shape == (5,)
    with pytest.raises(ChunkError, match=rf"{folder}: array lidar: chunk 2 \(rows 8-9\): "
                       r"lidar/c/2/0 does not decode \(.+\)") as caught:
        lidar[8:]
    assert not caught.value.missing and caught.value.index == 2


def test_a_missing_stored_frames_chunk_is_named(tmp_path: Path) -> None:
    folder = tmp_path / "s.zarr"
    _writer_shard(folder)
    (folder / "image" / "c" / "0").unlink()
    assert zarr.open_group(str(folder), mode="r")["image"][1] == b""  # zarr: empty files
    with pytest.raises(ChunkError, match=r"array image: chunk 0 \(rows 0-3\): no chunk file "
                       "image/c/0"):
        _open(folder)["image"][1]


def test_a_shard_array_survives_pickling(tmp_path: Path) -> None:
    """DataLoader worker processes get copies of the loader's arrays."""
    import pickle

    _zarr_shard(tmp_path / "s.zarr")
    label = _open(tmp_path / "s.zarr")["label"]
    label[0]
    copy = pickle.loads(pickle.dumps(label))
    np.testing.assert_array_equal(copy[2:6], label[2:6])
