"""Recording days in a time zone, and the choice of test/val/train days."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from paad_data.errors import SplitError, UsageError
from paad_data.splitting import choose_days, day_of, default_test_count, fold_plans, parse_tz
from paad_data.splitting.days import recording_days

# 2021-06-01 03:30 UTC is still 2021-05-31 in Chicago (UTC-5 in summer).
EARLY_UTC_NS = (1_622_505_600 + 3 * 3600 + 1800) * 1_000_000_000
DAYS7 = [f"2021-06-0{d}" for d in range(1, 8)]


def test_day_in_utc_and_in_an_iana_zone() -> None:
    assert day_of(EARLY_UTC_NS, parse_tz("UTC")) == "2021-06-01"
    assert day_of(EARLY_UTC_NS, parse_tz("America/Chicago")) == "2021-05-31"
    assert day_of(EARLY_UTC_NS, parse_tz("Asia/Tokyo")) == "2021-06-01"


def test_last_nanosecond_before_midnight_stays_on_its_day() -> None:
    midnight_ns = 1_622_505_600 * 1_000_000_000
    assert day_of(midnight_ns - 1, dt.UTC) == "2021-05-31"
    assert day_of(midnight_ns, dt.UTC) == "2021-06-01"


def test_unknown_zone_is_a_usage_error() -> None:
    with pytest.raises(UsageError, match="Mars/Olympus"):
        parse_tz("Mars/Olympus")


def test_override_wins_over_the_computed_day() -> None:
    days = recording_days(
        ["a", "b"], [EARLY_UTC_NS, EARLY_UTC_NS], parse_tz("America/Chicago"), {"b": "2021-07-04"}
    )
    assert days == {"a": "2021-05-31", "b": "2021-07-04"}


def test_malformed_override_is_refused() -> None:
    with pytest.raises(SplitError, match="YYYY-MM-DD"):
        recording_days(["a"], [0], dt.UTC, {"a": "4 July"})


@pytest.mark.parametrize(("n_days", "expected"), [(2, 1), (3, 1), (4, 2), (7, 2)])
def test_default_test_count(n_days: int, expected: int) -> None:
    assert default_test_count(n_days) == expected
    plan = choose_days(DAYS7[:n_days])
    assert plan.test == tuple(DAYS7[n_days - expected : n_days])


def test_one_day_is_refused() -> None:
    with pytest.raises(SplitError, match="at least 2"):
        choose_days(["2021-06-01"])


def test_test_count_takes_the_last_days_outside_val() -> None:
    plan = choose_days(DAYS7, test_count=2, val_days=["2021-06-07"])
    assert plan.test == ("2021-06-05", "2021-06-06")
    assert plan.val == ("2021-06-07",)
    assert plan.train == tuple(DAYS7[:4])


def test_day_in_two_splits_is_refused() -> None:
    with pytest.raises(SplitError, match=r"2021-06-03.*one split"):
        choose_days(DAYS7, test_days=["2021-06-03"], val_days=["2021-06-03"])


def test_missing_test_day_lists_the_days_present() -> None:
    with pytest.raises(SplitError, match=r"2021-06-09.*2021-06-01, 2021-06-02, 2021-06-03"):
        choose_days(DAYS7[:3], test_days=["2021-06-09"])


def test_no_training_day_left_is_refused() -> None:
    with pytest.raises(SplitError, match="training"):
        choose_days(DAYS7[:2], test_days=["2021-06-01"], val_days=["2021-06-02"])
    with pytest.raises(SplitError, match="training"):
        choose_days(DAYS7[:3], test_count=3)


def test_both_test_choices_is_a_usage_error() -> None:
    with pytest.raises(UsageError):
        choose_days(DAYS7, test_days=["2021-06-01"], test_count=1)


def test_folds_hold_out_each_day_once() -> None:
    plans = fold_plans(DAYS7, val_days=["2021-06-07"])
    assert [p.test for p in plans] == [(d,) for d in DAYS7[:6]]
    for p in plans:
        assert set(p.train) == set(DAYS7[:6]) - set(p.test)
        assert p.val == ("2021-06-07",)


@given(
    st.sets(st.dates(dt.date(2020, 1, 1), dt.date(2022, 12, 31)), min_size=2, max_size=12),
    st.data(),
)
def test_plan_partitions_the_days(dates: set[dt.date], data: st.DataObject) -> None:
    days = sorted(d.isoformat() for d in dates)
    n_val = data.draw(st.integers(0, len(days) - 2))
    val = data.draw(st.permutations(days))[:n_val]
    count = data.draw(st.integers(1, len(days) - n_val - 1))
    plan = choose_days(days, test_count=count, val_days=val)
    parts = [set(plan.train), set(plan.test), set(plan.val)]
    assert sum(map(len, parts)) == len(days)
    assert set().union(*parts) == set(days)
    assert plan.test == tuple(sorted(set(days) - set(val)))[-count:]


@given(st.integers(-(2**62), 2**62))
def test_utc_day_matches_numpy_calendar(stamp_ns: int) -> None:
    expected = str(np.datetime64(stamp_ns, "ns").astype("datetime64[D]"))
    assert day_of(stamp_ns, parse_tz("UTC")) == expected
