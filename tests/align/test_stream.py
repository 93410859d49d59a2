"""The streaming aligner agrees with the whole-recording statement of alignment."""

from __future__ import annotations

import numpy as np
from batch_oracle import align_batch  # the plain statement of what the aligner computes
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data.align import ROLES, AlignSettings, StampTracker, StreamingAligner

S = 1_000_000_000
MS = 1_000_000
SETTINGS = AlignSettings(
    rate_hz=3.0, horizon=10, reaction_ns=0,
    max_age_ns={"camera": 200 * MS, "lidar": 200 * MS, "plan": 500 * MS, "mode": S},
    lag_ns=S,
)


def run_stream(events: list[tuple[int, str, int, object]], cfg: AlignSettings = SETTINGS):
    """``events``: (receive_ns, role, time_ns, payload), fed in receive order."""
    aligner = StreamingAligner(cfg)
    out = []
    for receive, role, time, payload in sorted(events, key=lambda e: (e[0], ROLES.index(e[1]))):
        out += aligner.push(role, time, receive, payload)
    out += aligner.finish()
    return out, {k: v for k, v in aligner.drops.items() if v}


def regular(role: str, start: int, end: int, period: int, delay: int = 0, payload=None):
    return [(t + delay, role, t, payload if payload is not None else (role, t))
            for t in range(start, end, period)]


def test_message_one_ns_after_tick_is_never_used() -> None:
    events = []
    for role in ("lidar", "plan"):
        events += regular(role, 0, 10 * S, 100 * MS)
    events += [(t, "mode", t, True) for t in range(0, 10 * S, 100 * MS)]
    events += [(0, "camera", 0, "first"), (S // 3 + 1, "camera", S // 3 + 1, "late")]
    events += regular("camera", S // 2, 10 * S, 100 * MS)
    samples, _ = run_stream(events)
    by_tick = {s.tick_ns: s for s in samples}
    assert by_tick[0].inputs["camera"] == "first"
    # Tick 1 is at 333_333_333 ns; the frame at +1 ns is in its future.
    assert by_tick.get(333_333_333) is None or by_tick[333_333_333].inputs["camera"] == "first"


def test_stale_camera_ticks_are_dropped_and_counted() -> None:
    events = []
    for role in ("lidar", "plan"):
        events += regular(role, 0, 20 * S, 100 * MS)
    events += [(t, "mode", t, True) for t in range(0, 20 * S, 100 * MS)]
    events += regular("camera", 0, 5 * S, 100 * MS) + regular("camera", 8 * S, 20 * S, 100 * MS)
    samples, drops = run_stream(events)
    assert drops["stale_camera"] == 8  # ticks in (5 s - 0.1 s + 0.2 s, 8 s)
    assert all(not (5 * S < s.tick_ns < 8 * S) for s in samples)


def test_camera_fallbacks_are_fresh_earlier_frames() -> None:
    events = []
    for role in ("lidar", "plan"):
        events += regular(role, 0, 10 * S, 50 * MS)
    events += [(t, "mode", t, True) for t in range(0, 10 * S, 100 * MS)]
    events += regular("camera", 0, 10 * S, 33 * MS, delay=40 * MS)
    samples, _ = run_stream(events)
    assert samples
    for s in samples:
        t_chosen = s.inputs["camera"][1]
        assert 0 <= s.tick_ns - t_chosen <= 200 * MS
        times = [f[1] for f in s.camera_fallbacks]
        assert times == sorted(times, reverse=True)
        assert all(s.tick_ns - 200 * MS <= t < t_chosen for t in times)


def test_starting_in_manual_and_censored_end() -> None:
    events = []
    for role in ("camera", "lidar", "plan"):
        events += regular(role, 0, 30 * S, 100 * MS)
    # Manual until 5 s, autonomous until 20 s, manual again until the end at 30 s.
    events += [(t, "mode", t, 5 * S <= t < 20 * S) for t in range(0, 30 * S, 100 * MS)]
    samples, drops = run_stream(events)
    assert drops == {"not_autonomous": sum(1 for k in range(91)
                                          if not 5 * S <= round(k * S / 3) < 20 * S + 100 * MS)}
    assert min(s.tick_ns for s in samples) >= 5 * S
    last = max(samples, key=lambda s: s.tick_ns)
    # The last autonomous tick, 1/3 s before the disengagement at 20 s.
    assert last.tick_ns == 19_666_666_667
    assert last.label.tolist() == [0] + [1] * 9
    # Mode ending while autonomous: the last 3 s of ticks are censored, not normal.
    events2 = [e for e in events if e[1] != "mode"]
    events2 += [(t, "mode", t, True) for t in range(0, 30 * S, 100 * MS)]
    samples2, drops2 = run_stream(events2)
    last_mode = 30 * S - 100 * MS
    assert drops2["censored_end"] == sum(
        1 for k in range(90) if round(k * S / 3) + round(9 * S / 3) > last_mode)
    assert all(not s.label.any() for s in samples2)


def test_stamp_tracker_fallbacks_and_duplicates() -> None:
    tr = StampTracker("header")
    assert tr.time_ns(0, 5) == 5
    assert tr.time_ns(100, 120) == 100
    assert tr.time_ns(100, 130) is None  # duplicate
    assert tr.time_ns(90, 140) == 140  # backwards: receive time from now on
    assert tr.fallback == "stamp_backwards"
    assert tr.time_ns(150, 140) is None  # receive time repeats: duplicate too
    tr2 = StampTracker("header", jump_ns=S)
    assert tr2.time_ns(10 * S, 8 * S) == 8 * S
    assert tr2.fallback == "stamp_jump"
    assert StampTracker("receive").time_ns(7, 9) == 9


@st.composite
def recordings(draw):
    events = []
    times = {}
    auto_at = {}
    for role, period in (("camera", 33), ("lidar", 25), ("plan", 100), ("mode", 100)):
        n = draw(st.integers(0, 60 if role != "mode" else 80))
        start = draw(st.integers(0, 2000))
        gaps = draw(st.lists(st.integers(1, 4 * period), min_size=n, max_size=n))
        delays = draw(st.lists(st.integers(0, 900), min_size=n, max_size=n))
        recv = start * MS + np.cumsum(np.array(gaps, dtype=np.int64) * MS)
        stamps = recv - np.array(delays, dtype=np.int64) * MS
        stamps = np.unique(stamps)
        recv = recv[: len(stamps)]
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        order = np.sort(rng.permutation(len(stamps)))
        mapping = dict(zip(recv.tolist(), stamps[order].tolist(), strict=True))
        # Keep each message's delay under the lag: receive >= stamp.
        pairs = [(max(r, s), s) for r, s in mapping.items()]
        times[role] = sorted(s for _, s in pairs)
        if role == "mode":
            flags = draw(st.lists(st.booleans(), min_size=len(pairs), max_size=len(pairs)))
            auto_at = dict(zip(times[role], flags, strict=True))
        for r, s in pairs:
            events.append((r, role, s, auto_at[s] if role == "mode" else (role, s)))
    return events, times, auto_at


@settings(max_examples=150, deadline=None)
@given(recordings(), st.integers(0, 2 * S))
def test_streaming_matches_batch(rec, reaction_ns) -> None:
    events, times, auto_at = rec
    cfg = AlignSettings(
        rate_hz=3.0, horizon=10, reaction_ns=reaction_ns,
        max_age_ns={"camera": 200 * MS, "lidar": 200 * MS, "plan": 500 * MS, "mode": S},
        lag_ns=S,
    )
    samples, drops = run_stream(events, cfg)
    auto = [auto_at[t] for t in times["mode"]]
    batch = align_batch(times, auto, cfg)
    assert [s.tick_ns for s in samples] == batch.ticks_ns.tolist()
    assert drops == batch.drops
    if samples:
        assert np.array_equal(np.stack([s.label for s in samples]), batch.labels)
    for i, s in enumerate(samples):
        for role in ("camera", "lidar", "plan"):
            assert s.inputs[role] == (role, times[role][batch.chosen[role][i]])


def _with_gap(gap_ns: int, quiet: tuple[str, ...] = ROLES) -> list[tuple[int, str, int, object]]:
    """Every stream for 20 s, then the ``quiet`` ones silent for ``gap_ns`` (the others
    go on), then all of them for 20 s more: a clock jump, or a stalled driver."""
    events = []
    periods = {"camera": 33 * MS, "lidar": 25 * MS, "plan": 100 * MS, "mode": 100 * MS}
    for role, period in periods.items():
        if role in quiet:
            times = [*range(0, 20 * S, period), *range(20 * S + gap_ns, 40 * S + gap_ns, period)]
        else:
            times = list(range(0, 40 * S + gap_ns, period))
        for t in times:
            payload = bool(t < 30 * S or t > 35 * S) if role == "mode" else (role, t)
            events.append((t + 3 * MS, role, t, payload))
    return events


def test_a_long_gap_is_counted_like_tick_by_tick() -> None:
    cfg = AlignSettings(rate_hz=3.0, horizon=10, reaction_ns=0, lag_ns=S,
                        max_age_ns={"camera": 200 * MS, "lidar": 200 * MS, "plan": 500 * MS,
                                    "mode": S})
    for quiet in (ROLES, ("camera",), ("plan", "mode")):
        events = _with_gap(600 * S, quiet)
        samples, drops = run_stream(events, cfg)
        times = {role: sorted(t for _, r, t, _ in events if r == role) for role in ROLES}
        auto_at = {t: p for _, r, t, p in events if r == "mode"}
        batch = align_batch(times, [auto_at[t] for t in times["mode"]], cfg)
        assert [s.tick_ns for s in samples] == batch.ticks_ns.tolist(), quiet
        assert drops == batch.drops, quiet
        assert sum(drops.values()) + len(samples) > 3 * 600


def test_a_gap_of_months_is_not_walked_tick_by_tick() -> None:
    import time

    started = time.perf_counter()
    samples, drops = run_stream(_with_gap(120 * 86_400 * S))
    assert time.perf_counter() - started < 10.0  # tick by tick: 31 million ticks
    gap_ticks = 120 * 86_400 * 3
    assert gap_ticks - 10 <= drops["stale_camera"] <= gap_ticks + 10
    assert len(samples) > 100
