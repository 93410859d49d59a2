"""The tick grid and the causal as-of join."""

from __future__ import annotations

import numpy as np
from batch_oracle import asof_index, stale_mask, tick_grid  # tests/align is on sys.path
from hypothesis import given
from hypothesis import strategies as st

S = 1_000_000_000


def test_tick_grid_is_3_hz_and_inclusive() -> None:
    ticks = tick_grid(10 * S, 11 * S, 3.0)
    assert ticks.tolist() == [10 * S, 10 * S + 333_333_333, 10 * S + 666_666_667, 11 * S]


def test_message_one_ns_after_the_tick_is_not_used() -> None:
    times = np.array([0, S, 2 * S + 1])
    idx = asof_index(times, np.array([2 * S]))
    assert idx.tolist() == [1]
    assert asof_index(times, np.array([2 * S + 1])).tolist() == [2]


def test_stale_and_missing() -> None:
    times = np.array([S])
    ticks = np.array([0, S, S + 200_000_000, S + 200_000_001])
    idx = asof_index(times, ticks)
    assert stale_mask(times, idx, ticks, 200_000_000).tolist() == [True, False, False, True]


@given(
    st.lists(st.integers(0, 10**12), min_size=1, max_size=40, unique=True),
    st.lists(st.integers(0, 10**12), min_size=1, max_size=40),
)
def test_asof_picks_the_latest_not_later_time(times: list[int], ticks: list[int]) -> None:
    t = np.array(sorted(times), dtype=np.int64)
    idx = asof_index(t, np.array(ticks))
    for tick, i in zip(ticks, idx.tolist(), strict=True):
        earlier = [x for x in t.tolist() if x <= tick]
        assert (i == -1) == (not earlier)
        if earlier:
            assert t[i] == max(earlier)
