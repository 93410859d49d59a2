"""The same synthetic recording in every format extracts to the same arrays."""

from __future__ import annotations

import numpy as np
import pytest
import zarr

from paad_data import names
from paad_data.extraction.run import extract
from paad_data.store import layout

FORMATS = ("bag", "ros2", "ros2-mcap", "mcap", "mcap-cdr")


@pytest.fixture(scope="module")
def arrays_by_format(tmp_path_factory):
    synth = pytest.importorskip("paad_data.synth")
    out = {}
    for fmt in FORMATS:
        root = tmp_path_factory.mktemp(fmt.replace("-", "_"))
        (rec,) = synth.synthesize(root / "rec", days=1, recordings_per_day=1, minutes=0.4,
                                  fmt=fmt, seed=3)
        (result,) = extract([rec], root / "ds")
        group = zarr.open_group(str(layout.shard_path(root / "ds", result.shard)), mode="r")
        out[fmt] = {name: group[name][:] for name in names.SHARD_ARRAYS}
    return out


@pytest.mark.parametrize("fmt", FORMATS[1:])
def test_format_gives_the_same_arrays_as_the_ros1_bag(arrays_by_format, fmt) -> None:
    ref = arrays_by_format["bag"]
    assert len(ref[names.ARR_STAMP]) > 10
    for name in names.SHARD_ARRAYS:
        np.testing.assert_array_equal(arrays_by_format[fmt][name], ref[name], err_msg=name)
