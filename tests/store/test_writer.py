"""The shard writer's chunk files read back through zarr exactly; partial chunks, codecs."""

from __future__ import annotations

import numpy as np
import pytest
import zarr
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data.store.writer import ArraySpec, ShardWriter

SPECS = [ArraySpec("a", (3, 4), "uint8"), ArraySpec("b", (5,), "float32"),
         ArraySpec("t", (), "int64")]


@pytest.mark.parametrize("compressor", ["none", "blosc-lz4", "zstd"])
@settings(max_examples=8, deadline=None)
@given(n=st.integers(1, 40), chunk=st.integers(1, 16), seed=st.integers(0, 1000))
def test_written_arrays_read_back_equal(tmp_path_factory, compressor, n, chunk, seed) -> None:
    rng = np.random.default_rng(seed)
    rows = [{"a": rng.integers(0, 255, (3, 4), dtype=np.uint8),
             "b": rng.normal(size=5).astype(np.float32), "t": np.int64(rng.integers(0, 2**62))}
            for _ in range(n)]
    path = tmp_path_factory.mktemp("w") / "s.zarr"
    writer = ShardWriter(path, SPECS, chunk, compressor)
    for row in rows:
        writer.append(row)
    assert writer.close({"n_samples": n}) == n
    g = zarr.open_group(str(path), mode="r")
    assert g.attrs["n_samples"] == n
    for spec in SPECS:
        arr = g[spec.name]
        assert arr.shape == (n, *spec.sample_shape)
        assert arr.chunks == (chunk, *spec.sample_shape)
        np.testing.assert_array_equal(arr[:], np.stack([r[spec.name] for r in rows]))


def test_refuses_an_existing_folder(tmp_path) -> None:
    (tmp_path / "s.zarr").mkdir()
    with pytest.raises(FileExistsError):
        ShardWriter(tmp_path / "s.zarr", SPECS, 4, "none")


def _zarr_codecs(compressor: str, itemsize: int) -> list[object] | None:
    from zarr.codecs import BloscCodec

    if compressor == "none":
        return None
    shuffle = "shuffle" if itemsize > 1 else "noshuffle"
    cname, level = ("lz4", 5) if compressor == "blosc-lz4" else ("zstd", 3)
    return [BloscCodec(cname=cname, clevel=level, shuffle=shuffle, typesize=itemsize)]


@pytest.mark.parametrize("compressor", ["none", "blosc-lz4", "zstd"])
@pytest.mark.parametrize(("sample_shape", "dtype"), [((240, 320, 3), "uint8"), ((1081,), "float32"),
                                                     ((), "int64"), ((9, 2), "float32"),
                                                     ((10,), "uint8")])
def test_the_metadata_is_what_zarr_writes(tmp_path, compressor, sample_shape, dtype) -> None:
    """The hand-written zarr.json of an array equals zarr's own for the same array."""
    import json

    from paad_data.store.writer import array_metadata

    group = zarr.open_group(str(tmp_path / "z.zarr"), mode="w", zarr_format=3)
    group.create_array("x", shape=(37, *sample_shape), chunks=(32, *sample_shape),
                       dtype=dtype, fill_value=0,
                       compressors=_zarr_codecs(compressor, np.dtype(dtype).itemsize),
                       chunk_key_encoding={"name": "default", "separator": "/"})
    theirs = json.loads((tmp_path / "z.zarr" / "x" / "zarr.json").read_text())
    ours = array_metadata(ArraySpec("x", sample_shape, dtype), 37, 32, compressor)
    assert ours == theirs
    assert json.dumps(ours, indent=2) == json.dumps(theirs, indent=2)  # 0 and 0.0 alike


def test_per_array_compressors_and_group_attributes(tmp_path) -> None:
    import json

    specs = [ArraySpec("img", (2, 2, 3), "uint8", "none"), ArraySpec("v", (3,), "float32")]
    path = tmp_path / "s.zarr"
    writer = ShardWriter(path, specs, 4, "blosc-lz4")
    for i in range(6):
        writer.append({"img": np.full((2, 2, 3), i, np.uint8), "v": np.full(3, i, np.float32)})
    writer.close({"nested": {"a": [1, 2]}, "n": 6})
    codecs = {s.name: [c["name"] for c in json.loads((path / s.name / "zarr.json").read_text())
                       ["codecs"]] for s in specs}
    assert codecs == {"img": ["bytes"], "v": ["bytes", "blosc"]}
    g = zarr.open_group(str(path), mode="r")
    assert g.attrs["nested"] == {"a": [1, 2]} and g.attrs["n"] == 6
    assert g["img"][:, 0, 0, 0].tolist() == list(range(6))
    assert g["v"][:, 2].tolist() == [float(i) for i in range(6)]


@settings(max_examples=10, deadline=None)
@given(sizes=st.lists(st.integers(0, 300), min_size=1, max_size=40), chunk=st.integers(1, 16),
       seed=st.integers(0, 1000))
def test_variable_length_bytes_are_what_zarr_writes(tmp_path_factory, sizes, chunk,
                                                    seed) -> None:
    """Stored frames (one bytes element per sample): the writer's zarr.json and every chunk
    file equal what zarr writes for the same array with ``dtype="variable_length_bytes"``
    (edge chunks padded with b""), and zarr reads them back."""
    import json
    import warnings

    from paad_data.store.writer import VLEN_BYTES

    rng = np.random.default_rng(seed)
    items = [rng.integers(0, 256, size, dtype=np.uint8).tobytes() for size in sizes]
    items = [item or b"x" for item in items]  # a frame file is never empty
    root = tmp_path_factory.mktemp("v")
    writer = ShardWriter(root / "ours.zarr", [ArraySpec("image", (), VLEN_BYTES)], chunk, "none")
    for item in items:
        writer.append({"image": item})
    writer.close({})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zarr: the data type has no v3 specification yet
        group = zarr.open_group(str(root / "theirs.zarr"), mode="w", zarr_format=3)
        theirs = group.create_array("image", shape=(len(items),), chunks=(chunk,),
                                    dtype="variable_length_bytes", compressors=None,
                                    chunk_key_encoding={"name": "default", "separator": "/"})
        theirs[:] = np.array(items, dtype=object)
        ours = zarr.open_group(str(root / "ours.zarr"), mode="r")["image"]
        assert list(ours[:]) == items
    a, b = root / "ours.zarr" / "image", root / "theirs.zarr" / "image"
    assert json.loads((a / "zarr.json").read_text()) == json.loads((b / "zarr.json").read_text())
    assert (a / "zarr.json").read_text() == (b / "zarr.json").read_text()
    files = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    for rel in files:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_chunk_files_read_variable_length_bytes(tmp_path) -> None:
    from paad_data.store.chunks import ChunkFiles
    from paad_data.store.writer import VLEN_BYTES

    items = [bytes([i]) * (i + 1) for i in range(7)]
    writer = ShardWriter(tmp_path / "s.zarr", [ArraySpec("image", (), VLEN_BYTES)], 3, "none")
    for item in items:
        writer.append({"image": item})
    writer.close({})
    files = ChunkFiles.open(tmp_path / "s.zarr" / "image")
    assert files is not None and files.vlen
    got = [bytes(x) for k in range(3) for x in files.read(k)]
    assert got == items  # the edge chunk cut to the array's length
    (tmp_path / "s.zarr" / "image" / "c" / "1").write_bytes(b"\x03\x00\x00\x00\xff")
    from paad_data.errors import DatasetError

    with pytest.raises(DatasetError, match=r"array image: chunk 1 \(rows 3-5\): image/c/1 "
                       "does not decode"):
        files.read(1)
