"""Plan points from pose positions: a plan that cannot be stored as float32 is damaged."""

from __future__ import annotations

import warnings

import numpy as np
from hypothesis import assume, given
from hypothesis import strategies as st

from paad_data.sample.decode import points_from_xy

N_POINTS = 9


@given(xy=st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True),
                             st.floats(allow_nan=True, allow_infinity=True)),
                   min_size=0, max_size=12))
def test_points_are_finite_float32_or_the_plan_is_damaged(xy: list[tuple[float, float]]) -> None:
    arr = np.array(xy, dtype=np.float64).reshape(-1, 2)[:N_POINTS]
    fmax = float(np.finfo(np.float32).max)
    with np.errstate(invalid="ignore"):  # just past float32's top, rounding decides
        assume(not ((np.abs(arr) > fmax) & (np.abs(arr) < fmax * (1 + 2**-23))).any())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning on the way
        out = points_from_xy(len(xy), arr, N_POINTS)
    fits = bool(np.all(np.isfinite(arr) & (np.abs(arr) <= fmax)))
    if len(xy) < 2 or not fits:
        assert out is None
        return
    assert out is not None and out.dtype == np.float32 and out.shape == (N_POINTS, 2)
    assert np.isfinite(out[: len(arr)]).all() and np.isnan(out[len(arr):]).all()
    np.testing.assert_array_equal(out[: len(arr)], arr.astype(np.float32))
