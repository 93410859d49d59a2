"""The shard writer's chunk files read back through zarr exactly; partial chunks, codecs."""

from __future__ import annotations

import numpy as np
import pytest
import zarr
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data.dataset.writer import ArraySpec, ShardWriter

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
