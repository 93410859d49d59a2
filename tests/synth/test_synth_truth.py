"""The sidecar tells the truth about the recording beside it; the same seed gives the same
messages in every format."""

from __future__ import annotations

import datetime as dt
import itertools
from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from synth_support import DAY, SEED, digest, raw_messages, stamp_ns

from paad_data.synth import (
    FORMATS,
    TOPICS,
    day_date,
    read_truth,
    recording_name,
    start_time_ns,
    synthesize,
    truth_path,
)

CHICAGO = ZoneInfo("America/Chicago")


def _mode_transitions(path: Path) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """(stamp, log time) of each autonomous->manual and manual->autonomous transition."""
    down, up = [], []
    last = None
    for topic, _t, log_ns, msg in raw_messages(path):
        if topic != TOPICS["mode"]:
            continue
        if last == 2 and msg.drive_mode == 1:
            down.append((stamp_ns(msg), log_ns))
        if last == 1 and msg.drive_mode == 2:
            up.append((stamp_ns(msg), log_ns))
        last = msg.drive_mode
    return down, up


@pytest.mark.parametrize("fmt", FORMATS)
def test_sidecar_disengagements_match_drive_mode_transitions(
    recordings: dict[str, Path], fmt: str
) -> None:
    path = recordings[fmt]
    truth = read_truth(path)
    down, up = _mode_transitions(path)
    assert len(down) >= 1 and len(up) >= 1
    assert [s for s, _ in down] == truth["disengagements_ns"]
    assert [s for s, _ in up] == truth["reengagements_ns"]
    logged = [f["disengage"]["log_ns"] for f in truth["failures"] if f["disengage"]]
    assert [log for _, log in down] == logged
    for f in truth["failures"]:
        assert f["cause"]["ns"] < f["onset"]["ns"]
        if f["disengage"]:
            assert f["onset"]["ns"] < f["disengage"]["ns"]
            assert f["disengage"]["s"] == pytest.approx(
                (f["disengage"]["ns"] - truth["start_ns"]) / 1e9, abs=1e-6)


def test_sidecar_describes_the_recording(recordings: dict[str, Path]) -> None:
    path = recordings["bag"]
    assert truth_path(path) == path.with_name(path.name + ".truth.json")
    truth = read_truth(path)
    assert truth["seed"] == SEED and truth["format"] == "bag"
    assert truth["day"] == day_date(DAY).isoformat()
    assert {r["topic"] for r in truth["topics"].values()} == set(TOPICS.values())
    assert truth["topics"]["camera"]["rate_hz"] == 30.0
    first = min(stamp_ns(msg) for _, _, _, msg in raw_messages(path))
    assert first == truth["start_ns"]
    local = dt.datetime.fromtimestamp(truth["start_ns"] / 1e9, tz=CHICAGO)
    assert 9 <= local.hour < 17
    for occ in truth["occlusions"]:
        assert occ["kind"] in ("camera", "lidar", "both")
        assert occ["start"]["ns"] < occ["end"]["ns"]


def test_same_seed_same_content_in_every_format(recordings: dict[str, Path]) -> None:
    digests = {fmt: digest(path) for fmt, path in recordings.items()}
    reference = digests["bag"]
    assert set(reference) == set(TOPICS.values())
    for fmt, found in digests.items():
        assert found == reference, fmt


def test_seed_changes_content(tmp_path: Path) -> None:
    a = synthesize(tmp_path / "a", days=1, recordings_per_day=1, minutes=0.05, fmt="mcap-cdr",
                   seed=1)
    b = synthesize(tmp_path / "b", days=1, recordings_per_day=1, minutes=0.05, fmt="mcap-cdr",
                   seed=1)
    c = synthesize(tmp_path / "c", days=1, recordings_per_day=1, minutes=0.05, fmt="mcap-cdr",
                   seed=2)
    assert digest(a[0]) == digest(b[0])
    assert digest(a[0])[TOPICS["camera"]] != digest(c[0])[TOPICS["camera"]]


def test_days_are_distinct_dates_and_existing_outputs_are_refused(tmp_path: Path) -> None:
    paths = synthesize(tmp_path, days=2, recordings_per_day=2, minutes=0.02, fmt="bag", seed=3)
    days = [read_truth(p)["day"] for p in paths]
    assert days == ["2021-06-01", "2021-06-01", "2021-06-02", "2021-06-02"]
    assert all(truth_path(p).exists() for p in paths)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]
    from paad_data.errors import UsageError

    with pytest.raises(UsageError, match="already exists"):
        synthesize(tmp_path, days=2, recordings_per_day=2, minutes=0.02, fmt="bag", seed=3)
    with pytest.raises(UsageError, match="not one of"):
        synthesize(tmp_path, days=1, recordings_per_day=1, minutes=0.02, fmt="rosbag", seed=3)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31), st.integers(0, 60), st.integers(1, 12), st.floats(0.1, 20.0))
def test_start_times_are_working_hours_in_their_own_slot(
    seed: int, day: int, per_day: int, minutes: float
) -> None:
    starts = [start_time_ns(seed, day, r, per_day, minutes) for r in range(per_day)]
    for start in starts:
        local = dt.datetime.fromtimestamp(start / 1e9, tz=CHICAGO)
        assert local.date() == day_date(day)
        assert local.hour >= 9
    for a, b in itertools.pairwise(starts):
        assert b - a > minutes * 60e9  # never overlapping
    names = {recording_name("ros2", s) for s in starts}
    assert len(names) == per_day


def test_draft_camera_keeps_everything_but_the_pixels(tmp_path: Path) -> None:
    from paad_data.synth import Knobs

    full = synthesize(tmp_path / "full", days=1, recordings_per_day=1, minutes=0.05,
                      fmt="bag", seed=6)
    draft = synthesize(tmp_path / "draft", days=1, recordings_per_day=1, minutes=0.05,
                       fmt="bag", seed=6, knobs=Knobs(draft_camera=True))
    a, b = digest(full[0]), digest(draft[0])
    assert a[TOPICS["camera"]] != b[TOPICS["camera"]]
    for role in ("lidar", "plan", "mode"):
        assert a[TOPICS[role]] == b[TOPICS[role]], role
    sizes = [len(msg.data) for topic, _t, _l, msg in raw_messages(full[0])
             if topic == TOPICS["camera"]]
    assert 14_000 < float(np.mean(sizes)) < 30_000  # about 20 KiB per full frame


def test_a_reengagement_due_at_the_last_tick_is_after_the_end(tmp_path) -> None:
    """Seed 0, 1-minute recordings: a failure's re-engagement falls on the tick after the
    last one. It is after the end (None), not a mode message that was never written."""
    from paad_data.synth import read_truth, synthesize

    paths = synthesize(tmp_path, days=3, recordings_per_day=1, minutes=1.0, fmt="bag",
                       seed=0, workers=1)
    ends = []
    for path in paths:
        truth = read_truth(path)
        for failure in truth["failures"]:
            if failure["reengage"] is not None:
                assert failure["reengage"]["s"] < 60.0
            else:
                ends.append(path.name)
    assert ends  # the case is met
