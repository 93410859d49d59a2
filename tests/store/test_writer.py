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
