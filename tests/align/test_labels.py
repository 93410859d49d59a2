"""Labels from the drive mode: disengagements, reaction time, the censored end."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from paad_data.align import (
    NO_DISENGAGEMENT,
    censored,
    disengagements,
    horizon_labels,
    next_disengagement,
)

S = 1_000_000_000


def test_disengagement_is_first_manual_after_autonomous() -> None:
    times = np.array([0, 1, 2, 3, 4, 5, 6]) * S
    auto = np.array([False, True, True, False, False, True, False])
    assert disengagements(times, auto).tolist() == [3 * S, 6 * S]


def test_recording_that_starts_in_manual_has_no_disengagement_at_start() -> None:
    times = np.arange(5) * S
    auto = np.array([False, False, True, True, True])
    assert disengagements(times, auto).tolist() == []


def test_labels_turn_on_at_the_disengagement_step() -> None:
    ticks = np.array([0])
    d = next_disengagement(ticks, np.array([S]))  # 1 s later: step 3 at 3 Hz
    labels = horizon_labels(ticks, d, 3.0, 10, 0)
    assert labels[0].tolist() == [0, 0, 0, 1, 1, 1, 1, 1, 1, 1]


def test_reaction_time_moves_the_onset_earlier() -> None:
    ticks = np.array([0])
    d = next_disengagement(ticks, np.array([2 * S]))
    plain = horizon_labels(ticks, d, 3.0, 10, 0)[0]
    early = horizon_labels(ticks, d, 3.0, 10, S)[0]
    assert int(np.argmax(plain)) == 6
    assert int(np.argmax(early)) == 3


def test_two_disengagements_close_together_use_the_next_one() -> None:
    dis = np.array([S, 2 * S])
    ticks = np.array([0, S, S + S // 3])
    nxt = next_disengagement(ticks, dis)
    # At t = 1 s exactly, the disengagement at 1 s is not "after" t: the next is at 2 s.
    assert nxt.tolist() == [S, 2 * S, 2 * S]
    labels = horizon_labels(ticks, nxt, 3.0, 10, 0)
    assert int(np.argmax(labels[0])) == 3
    assert int(np.argmax(labels[1])) == 3
    assert int(np.argmax(labels[2])) == 2


def test_censored_end_only_without_a_known_disengagement() -> None:
    ticks = np.array([0, 5 * S, 8 * S])
    nxt = np.array([NO_DISENGAGEMENT, NO_DISENGAGEMENT, 9 * S])
    none = np.array([NO_DISENGAGEMENT] * 3)
    # Mode known until 10 s; a horizon of 10 steps at 3 Hz spans 3 s.
    cens = censored(ticks, nxt, 10 * S, rate_hz=3.0, horizon=10, reaction_ns=0)
    assert cens.tolist() == [False, False, False]
    cens = censored(ticks, none, 10 * S, rate_hz=3.0, horizon=10, reaction_ns=0)
    assert cens.tolist() == [False, False, True]
    # The reaction time lengthens the horizon that must be known.
    cens = censored(ticks, none, 10 * S, rate_hz=3.0, horizon=10, reaction_ns=2 * S + 1)
    assert cens.tolist() == [False, True, True]


@given(
    st.lists(st.integers(0, 20 * S), min_size=1, max_size=30),
    st.lists(st.integers(0, 20 * S), min_size=0, max_size=5),
    st.integers(0, 2 * S),
)
def test_labels_are_monotone_and_match_the_rule(
    ticks: list[int], dis: list[int], reaction_ns: int
) -> None:
    t = np.array(sorted(ticks), dtype=np.int64)
    d = np.array(sorted(set(dis)), dtype=np.int64)
    nxt = next_disengagement(t, d)
    labels = horizon_labels(t, nxt, 3.0, 10, reaction_ns)
    assert (np.diff(labels.astype(int), axis=1) >= 0).all()
    for row, tick in enumerate(t.tolist()):
        later = [x for x in d.tolist() if x > tick]
        for k in range(10):
            step = tick + round(k * S / 3.0)
            want = bool(later) and step >= later[0] - reaction_ns
            assert labels[row, k] == int(want)
