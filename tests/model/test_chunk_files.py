"""Chunk files read without zarr: the same values as zarr for every codec the shard writer
writes, a ChunkError where a chunk file is absent (zarr would read its fill) or cut short,
zarr itself for any other layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import zarr
from hypothesis import given, settings
from hypothesis import strategies as st
from zarr.codecs import BloscCodec, GzipCodec

from paad_data.errors import ChunkError, DatasetError
from paad_data.store.chunks import ChunkFiles
from paad_data.store.writer import ArraySpec, ShardWriter

SPECS = [ArraySpec("image", (6, 5, 3), "uint8"), ArraySpec("lidar", (11,), "float32"),
         ArraySpec("stamp", (), "int64"), ArraySpec("label", (4,), "uint8")]


def _write(folder: Path, compressor: str, n: int, chunk: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    data = {
        "image": rng.integers(0, 256, (n, 6, 5, 3), dtype=np.uint8),
        "lidar": rng.normal(0, 3, (n, 11)).astype(np.float32),
        "stamp": rng.integers(-(2**62), 2**62, n),
        "label": rng.integers(0, 2, (n, 4), dtype=np.uint8),
    }
    data["lidar"][rng.random((n, 11)) < 0.1] = np.nan
    writer = ShardWriter(folder, SPECS, chunk, compressor)
    for i in range(n):
        writer.append({k: v[i] for k, v in data.items()})
    writer.close({})
    return data


def _read_all(files: ChunkFiles) -> np.ndarray:
    count = -(-files.shape[0] // files.chunk_len)
    return np.concatenate([files.read(i) for i in range(count)])


@pytest.mark.parametrize("compressor", ["blosc-lz4", "zstd", "none"])
@settings(max_examples=6, deadline=None)
@given(n=st.integers(1, 40), chunk=st.integers(1, 16), seed=st.integers(0, 2**16))
def test_every_writer_codec_reads_as_zarr_reads_it(
    tmp_path_factory: pytest.TempPathFactory, compressor: str, n: int, chunk: int, seed: int
) -> None:
    folder = tmp_path_factory.mktemp("shard") / "s.zarr"
    data = _write(folder, compressor, n, chunk, seed)
    group = zarr.open_group(str(folder), mode="r")
    for spec in SPECS:
        files = ChunkFiles.open(folder / spec.name)
        assert files is not None and files.chunk_len == chunk
        got = _read_all(files)
        assert got.dtype == np.dtype(spec.dtype)
        want = np.asarray(group[spec.name][:])
        np.testing.assert_array_equal(got, want)  # NaN where NaN
        np.testing.assert_array_equal(got, data[spec.name])
        last = files.read(files.shape[0] // chunk - (n % chunk == 0))
        assert last.shape[0] == (n % chunk or chunk)


def test_an_absent_chunk_file_is_an_error_not_the_fill_value(tmp_path: Path) -> None:
    group = zarr.open_group(str(tmp_path / "s.zarr"), mode="w", zarr_format=3)
    array = group.create_array("lidar", shape=(10, 3), chunks=(4, 3), dtype="float32",
                               fill_value=float("nan"), compressors=BloscCodec(cname="lz4"))
    array[:4] = 1.0  # chunks 1 and 2 are never written: zarr reads them as its fill
    assert np.isnan(np.asarray(array[4:])).all()
    files = ChunkFiles.open(tmp_path / "s.zarr" / "lidar")
    assert files is not None
    assert not (tmp_path / "s.zarr" / "lidar" / "c" / "1" / "0").exists()
    np.testing.assert_array_equal(files.read(0), np.ones((4, 3), np.float32))
    with pytest.raises(ChunkError, match=r"s.zarr: array lidar: chunk 2 \(rows 8-9\): no "
                       "chunk file lidar/c/2/0") as caught:
        files.read(2)
    assert caught.value.missing and caught.value.index == 2 and caught.value.rows == (8, 10)


def test_other_layouts_are_left_to_zarr(tmp_path: Path) -> None:
    group = zarr.open_group(str(tmp_path / "s.zarr"), mode="w", zarr_format=3)
    group.create_array("gzip", shape=(8, 2), chunks=(4, 2), dtype="uint8",
                       compressors=GzipCodec())
    group.create_array("split", shape=(8, 4), chunks=(4, 2), dtype="uint8")
    group.create_array("sharded", shape=(8, 2), chunks=(4, 2), shards=(8, 2), dtype="uint8")
    group.create_array("dotted", shape=(8, 2), chunks=(4, 2), dtype="uint8",
                       chunk_key_encoding={"name": "default", "separator": "."})
    for name in ("gzip", "split", "sharded", "dotted", "absent"):
        assert ChunkFiles.open(tmp_path / "s.zarr" / name) is None, name


def test_a_damaged_chunk_file_names_itself(tmp_path: Path) -> None:
    folder = tmp_path / "s.zarr"
    _write(folder, "blosc-lz4", 8, 4, 0)
    chunk = folder / "lidar" / "c" / "1" / "0"
    chunk.write_bytes(chunk.read_bytes()[:-7])
    files = ChunkFiles.open(folder / "lidar")
    assert files is not None
    files.read(0)
    with pytest.raises(DatasetError, match=rf"{folder}: array lidar: chunk 1 \(rows 4-7\): "
                       r"lidar/c/1/0 does not decode \(\d+ bytes of a \d+-byte Blosc frame"
                       ) as caught:
        files.read(1)
    assert isinstance(caught.value, ChunkError) and not caught.value.missing
