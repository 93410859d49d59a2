"""Which days go to test, validation and training: chosen so that no day is in two splits."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from paad_data import names
from paad_data.errors import SplitError, UsageError


@dataclass(frozen=True)
class DayPlan:
    """The days of each split, each tuple sorted; no day appears twice."""

    train: tuple[str, ...]
    test: tuple[str, ...]
    val: tuple[str, ...] = ()

    def splits(self) -> dict[str, tuple[str, ...]]:
        """``{split name: days}`` for the splits that have days (val only when asked for)."""
        out = {names.SPLIT_TRAIN: self.train, names.SPLIT_TEST: self.test}
        if self.val:
            out[names.SPLIT_VAL] = self.val
        return out


def default_test_count(n_days: int) -> int:
    """Days held out for test when none are named: the last 2, or 1 with only 2 to 3 days."""
    if n_days < 2:
        raise SplitError(
            f"only {n_days} recording day(s) in the dataset: a day split needs at least 2; "
            "extract recordings from another day, or name day overrides in the config's [days]"
        )
    return 1 if n_days <= 3 else 2


def choose_days(
    days: Sequence[str],
    *,
    test_days: Sequence[str] | None = None,
    test_count: int | None = None,
    val_days: Sequence[str] = (),
) -> DayPlan:
    """Split the dataset's ``days`` into train, test and val.

    Named test days are taken as given; otherwise the last ``test_count`` days (the default
    of ``default_test_count``) that are not validation days, chronologically.
    """
    present = sorted(set(days))
    if test_days is not None and test_count is not None:
        raise UsageError("give either --test-days or --test-count, not both")
    val = _named(val_days, present, "--val-days")
    if test_days is not None:
        test = _named(test_days, present, "--test-days")
        both = sorted(set(test) & set(val))
        if both:
            raise SplitError(
                f"day(s) {', '.join(both)} named for both test and val: a day may be in one "
                "split only"
            )
    else:
        rest = [d for d in present if d not in val]
        count = default_test_count(len(present)) if test_count is None else test_count
        if count < 1:
            raise UsageError(f"--test-count {count}: hold out at least 1 day")
        if count >= len(rest):
            raise SplitError(
                f"--test-count {count}: only {len(rest)} day(s) outside val "
                f"({', '.join(rest)}), and training needs at least one"
            )
        test = tuple(rest[-count:])
    if not test:
        raise UsageError("--test-days: name at least one day")
    train = tuple(d for d in present if d not in test and d not in val)
    if not train:
        raise SplitError(
            f"no day left for training: test {', '.join(test)}"
            + (f", val {', '.join(val)}" if val else "")
            + "; hold out fewer days"
        )
    return DayPlan(train=train, test=test, val=val)


def fold_plans(days: Sequence[str], *, val_days: Sequence[str] = ()) -> list[DayPlan]:
    """Leave-one-day-out: one plan per day outside val, that day alone as test."""
    present = sorted(set(days))
    val = _named(val_days, present, "--val-days")
    rest = [d for d in present if d not in val]
    if len(rest) < 2:
        raise SplitError(
            "--folds needs at least 2 days outside val; the dataset has "
            + (", ".join(rest) or "none")
        )
    return [choose_days(present, test_days=[day], val_days=val) for day in rest]


def _named(requested: Sequence[str], present: list[str], option: str) -> tuple[str, ...]:
    """The requested days, sorted and unique, each checked to exist in the dataset."""
    seen = sorted(set(requested))
    if len(seen) != len(requested):
        dupes = sorted({d for d in requested if list(requested).count(d) > 1})
        raise SplitError(f"{option}: day(s) {', '.join(dupes)} named twice")
    missing = [d for d in seen if d not in present]
    if missing:
        raise SplitError(
            f"{option}: no recording on {', '.join(missing)}; the days present are "
            f"{', '.join(present)}"
        )
    return tuple(seen)
