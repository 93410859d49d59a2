"""Property tests of the pure scoring: score weights, alarms, disengagements, matching and
the LiDAR baseline, each against a plain loop or an invariant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from paad_data.align import disengagements
from paad_data.replay.alarms import (
    AlarmRule,
    anomaly_scores,
    match_alarms,
    raise_alarms,
    score_weights,
)
from paad_data.replay.baseline import LidarBaseline, baseline_scores, blocked_fraction

gammas = st.floats(0.05, 1.0)
probs = st.integers(1, 12).flatmap(lambda t: arrays(
    np.float64, st.tuples(st.integers(0, 30), st.just(t)), elements=st.floats(0.0, 1.0)))


@given(st.integers(1, 20), gammas)
def test_weights_sum_to_one_and_decay(horizon: int, gamma: float) -> None:
    w = score_weights(horizon, gamma)
    assert w.shape == (horizon,)
    assert math.isclose(w.sum(), 1.0, rel_tol=1e-12)
    assert np.all(np.diff(w) <= 1e-15)
    assert np.allclose(w[1:] / w[:-1], gamma)


@given(probs, gammas)
def test_score_is_a_weighted_mean(p: np.ndarray, gamma: float) -> None:
    s = anomaly_scores(p, gamma)
    assert s.shape == (len(p),)
    if len(p):
        assert np.all(s >= p.min(axis=1) - 1e-12) and np.all(s <= p.max(axis=1) + 1e-12)
        expected = [sum(gamma**k * row[k] for k in range(len(row))) /
                    sum(gamma**k for k in range(len(row))) for row in p]
        assert np.allclose(s, expected)


def test_score_of_the_paper_settings() -> None:
    """A failure predicted only at the first step scores beta, (1 - g) / (1 - g^T)."""
    p = np.zeros((2, 10))
    p[0, 0] = 1.0
    p[1] = 0.7
    s = anomaly_scores(p, 0.95)
    assert s[0] == pytest.approx(0.05 / (1 - 0.95**10))
    assert s[1] == pytest.approx(0.7)
    assert np.isnan(anomaly_scores(np.full((1, 10), np.nan), 0.95)[0])


def _alarms_loop(scores, armed, threshold, consecutive):
    out, run = [], 0
    for s, a in zip(scores, armed, strict=True):
        run = run + 1 if a and not math.isnan(s) and s > threshold else 0
        out.append(run == consecutive)
    return out


steps = st.integers(0, 60).flatmap(lambda n: st.tuples(
    arrays(np.float64, n, elements=st.sampled_from([0.0, 0.3, 0.5, 0.51, 0.9, np.nan])),
    arrays(np.bool_, n, elements=st.booleans(), fill=st.booleans())))


@given(steps, st.sampled_from([0.0, 0.3, 0.5]), st.integers(1, 5))
def test_alarms_match_a_loop(data, threshold: float, consecutive: int) -> None:
    scores, armed = data
    alarms = raise_alarms(scores, armed, threshold, consecutive)
    assert alarms.tolist() == _alarms_loop(scores, armed, threshold, consecutive)
    assert not (alarms & ~armed).any()  # never in manual mode
    # One alarm per run of high armed scores at most.
    high = armed & (np.nan_to_num(scores, nan=-1.0) > threshold)
    runs = int(np.sum(np.diff(np.concatenate([[0], high.astype(int)])) == 1))
    assert alarms.sum() <= runs


@given(steps, st.sampled_from([0.0, 0.3, 0.5]), st.integers(1, 5))
def test_the_step_by_step_rule_is_raise_alarms(data, threshold: float, consecutive: int
                                               ) -> None:
    """The onboard node's AlarmRule, one step at a time, raises replay's alarms."""
    scores, armed = data
    rule = AlarmRule(threshold, consecutive)
    online = [rule.step(float(s), bool(a)) for s, a in zip(scores, armed, strict=True)]
    assert online == raise_alarms(scores, armed, threshold, consecutive).tolist()


def test_manual_mode_resets_the_count() -> None:
    scores = np.ones(7)
    armed = np.array([1, 1, 0, 1, 1, 1, 1], dtype=bool)
    assert np.flatnonzero(raise_alarms(scores, armed, 0.5, 3)).tolist() == [5]
    with pytest.raises(ValueError, match="consecutive"):
        raise_alarms(scores, armed, 0.5, 0)


@given(arrays(np.bool_, st.integers(0, 40), elements=st.booleans()))
def test_disengagements_are_manual_after_autonomous(auto: np.ndarray) -> None:
    times = np.arange(len(auto), dtype=np.int64) * 100 + 7
    got = disengagements(times, auto).tolist()
    assert got == [int(times[i]) for i in range(1, len(auto)) if auto[i - 1] and not auto[i]]


stamps = st.lists(st.integers(0, 200), max_size=15, unique=True).map(
    lambda v: np.array(sorted(v), dtype=np.int64))


@settings(max_examples=300)
@given(stamps, stamps, st.integers(0, 40))
def test_matching_matches_a_loop(alarms: np.ndarray, dis: np.ndarray, window: int) -> None:
    m = match_alarms(alarms, dis, window)
    for i, d in enumerate(dis.tolist()):
        before = [a for a in alarms.tolist() if d - window <= a <= d]
        assert m.detected[i] == bool(before)
        assert m.lead_ns[i] == (d - min(before) if before else -1)
    for j, a in enumerate(alarms.tolist()):
        assert m.false_alarm[j] == (not any(a <= d <= a + window for d in dis.tolist()))
    assert m.n_detected + m.n_missed == len(dis)
    assert np.all(m.lead_ns[m.detected] <= window) and np.all(m.lead_ns[m.detected] >= 0)


def test_matching_edges() -> None:
    m = match_alarms([100, 200, 500], [300, 1000], 100)
    assert m.detected.tolist() == [True, False]
    assert m.lead_ns.tolist() == [100, -1]
    assert m.false_alarm.tolist() == [True, False, True]
    assert (m.n_disengagements, m.n_detected, m.n_missed, m.n_false) == (2, 1, 1, 2)


scans = st.integers(1, 6).flatmap(lambda n: st.tuples(
    arrays(np.float64, (n, 41), elements=st.sampled_from([0.1, 0.29, 0.3, 1.0, np.inf, np.nan])),
    arrays(np.float64, n, elements=st.floats(-2.4, 0.0)),
    arrays(np.float64, n, elements=st.floats(0.01, 0.2))))


@given(scans)
def test_blocked_fraction_matches_a_loop(data) -> None:
    ranges, start, step = data
    got = blocked_fraction(ranges, start, step)
    for row in range(len(ranges)):
        forward = [i for i in range(ranges.shape[1])
                   if abs(start[row] + i * step[row]) <= math.radians(45) + 1e-6]
        if not forward:
            assert np.isnan(got[row])
            continue
        blocked = sum(1 for i in forward if math.isfinite(ranges[row, i]) and ranges[row, i] < 0.3)
        assert got[row] == pytest.approx(blocked / len(forward))


def test_the_paper_scan_and_threshold() -> None:
    """1081 beams over -135..+135 deg: the forward 90 deg is the 361 beams 360..720."""
    ranges = np.full((3, 1081), 2.0)
    ranges[0, 360:721] = 0.2
    ranges[1, 360:667] = 0.2  # 307 of 361 = 85.04 %
    ranges[2, 359] = ranges[2, 721] = 0.0  # just outside the view
    f = blocked_fraction(ranges, [math.radians(-135)] * 3, [math.radians(0.25)] * 3)
    assert f.tolist() == [1.0, 307 / 361, 0.0]
    assert baseline_scores(f).tolist() == [1.0, 1.0, 0.0]
    assert baseline_scores([0.849, np.nan], LidarBaseline()).tolist()[0] == 0.0
    assert np.isnan(baseline_scores([np.nan])[0])
