"""Recording days: the calendar date of each recording's start in a time zone.

A recording's day is the date of its first sample's clock in ``--tz`` (UTC by default), unless
the extraction config named a day for it (``[days]``, for recordings that cross midnight or
whose clock was wrong): that override wins in every time zone.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping, Sequence
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from paad_data.errors import SplitError, UsageError

_NS_PER_S = 1_000_000_000


def parse_tz(name: str) -> dt.tzinfo:
    """The IANA time zone ``name`` (``UTC``, ``America/Chicago``); a clear error otherwise."""
    if name.upper() == "UTC":
        return dt.UTC
    try:
        return ZoneInfo(name)
    except (ZoneInfoNotFoundError, ValueError):
        raise UsageError(
            f"--tz {name!r}: not a known IANA time zone; use a name such as UTC or America/Chicago"
        ) from None


def day_of(start_ns: int, tz: dt.tzinfo) -> str:
    """The ISO date ``YYYY-MM-DD`` of the instant ``start_ns`` (Unix nanoseconds) in ``tz``."""
    seconds = start_ns // _NS_PER_S  # floor: an instant just before midnight stays on its day
    return dt.datetime.fromtimestamp(seconds, tz).date().isoformat()


def check_day(day: str, source: str) -> str:
    """``day`` if it is an ISO date, else a SplitError naming ``source``."""
    try:
        parsed = dt.date.fromisoformat(day)
    except (TypeError, ValueError):
        raise SplitError(f"{source}: {day!r} is not a day; write it as YYYY-MM-DD") from None
    if parsed.isoformat() != day:
        raise SplitError(f"{source}: {day!r} is not a day; write it as YYYY-MM-DD")
    return day


def recording_days(
    recordings: Sequence[str],
    start_ns: Sequence[int],
    tz: dt.tzinfo,
    overrides: Mapping[str, str],
) -> dict[str, str]:
    """The day of each recording (or shard): its override if it has one, else its start's
    date in ``tz``."""
    days: dict[str, str] = {}
    for name, start in zip(recordings, start_ns, strict=True):
        if name in overrides:
            days[name] = check_day(overrides[name], f"{name}: config [days] override")
        else:
            days[name] = day_of(int(start), tz)
    return days
