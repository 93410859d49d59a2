"""Pure scoring of a replay: anomaly scores, alarms, disengagements, and their matching.

REFERENCE.md, "Real-time test": ``s_t = beta * sum_k gamma^k * y_{t+k}`` over the model's
T outputs, with beta such that the weights sum to 1; an alarm when ``consecutive`` scores
in a row exceed the threshold, the count reset in manual mode. Arrays in, arrays out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
B = npt.NDArray[np.bool_]


def score_weights(horizon: int, gamma: float) -> F64:
    """``beta * gamma^k`` for k = 0..horizon-1; they sum to 1."""
    if horizon < 1:
        raise ValueError(f"horizon={horizon}: need at least one output")
    weights = np.power(float(gamma), np.arange(horizon, dtype=np.float64))
    return np.asarray(weights / weights.sum(), dtype=np.float64)


def anomaly_scores(probabilities: npt.ArrayLike, gamma: float) -> F64:
    """The score of each step from its (N, T) failure probabilities; NaN rows stay NaN."""
    probs = np.asarray(probabilities, dtype=np.float64)
    if probs.ndim != 2:
        raise ValueError(f"probabilities of shape {probs.shape}: expected (steps, horizon)")
    return probs @ score_weights(probs.shape[1], gamma)


def raise_alarms(scores: npt.ArrayLike, armed: npt.ArrayLike, threshold: float,
                 consecutive: int) -> B:
    """Where an alarm is raised: the step at which ``consecutive`` armed scores in a row
    exceed ``threshold``. One alarm per run: the run must break before the next.

    A step that is not armed (manual mode, or no score) or scores at or below the
    threshold resets the count; NaN scores never exceed it.
    """
    if consecutive < 1:
        raise ValueError(f"consecutive={consecutive}: must be at least 1")
    s = np.asarray(scores, dtype=np.float64)
    above = np.asarray(armed, dtype=bool) & (np.nan_to_num(s, nan=-np.inf) > threshold)
    # Length of the run of True ending at each step: index minus the last False before it.
    idx = np.arange(len(above))
    last_false = np.maximum.accumulate(np.where(above, -1, idx))
    run = idx - last_false
    return np.asarray(above & (run == consecutive), dtype=bool)


class AlarmRule:
    """``raise_alarms`` one step at a time, as an onboard node runs it: ``step`` says
    whether this step raises an alarm, given its score and whether it is armed."""

    def __init__(self, threshold: float, consecutive: int) -> None:
        if consecutive < 1:
            raise ValueError(f"consecutive={consecutive}: must be at least 1")
        self.threshold = float(threshold)
        self.consecutive = consecutive
        self.run = 0  # armed scores above the threshold in a row, up to this step

    def step(self, score: float, armed: bool) -> bool:
        above = armed and not math.isnan(score) and score > self.threshold
        self.run = self.run + 1 if above else 0
        return self.run == self.consecutive


@dataclass(frozen=True)
class Matching:
    """Alarms against disengagements: per disengagement whether it was detected and the
    lead time of its earliest alarm in the window; per alarm whether it was false."""

    disengagements_ns: I64
    alarms_ns: I64
    detected: B  # per disengagement
    lead_ns: I64  # per disengagement: disengagement minus first alarm in window; -1 if missed
    false_alarm: B  # per alarm

    @property
    def n_disengagements(self) -> int:
        return len(self.disengagements_ns)

    @property
    def n_detected(self) -> int:
        return int(self.detected.sum())

    @property
    def n_missed(self) -> int:
        return self.n_disengagements - self.n_detected

    @property
    def n_false(self) -> int:
        return int(self.false_alarm.sum())


def match_alarms(alarms_ns: npt.ArrayLike, disengagements_ns: npt.ArrayLike,
                 window_ns: int) -> Matching:
    """A disengagement at d is detected by an alarm at a with d - window <= a <= d; an
    alarm with no disengagement in [a, a + window] is a false detection."""
    alarms = np.sort(np.asarray(alarms_ns, dtype=np.int64))
    dis = np.sort(np.asarray(disengagements_ns, dtype=np.int64))
    return Matching(dis, alarms, *_detections(alarms, dis, window_ns),
                    ~_followed(alarms, dis, window_ns))


def _detections(alarms: I64, dis: I64, window_ns: int) -> tuple[B, I64]:
    """Per disengagement: detected, and the lead of the earliest alarm in its window."""
    if not len(alarms):
        return np.zeros(len(dis), dtype=bool), np.full(len(dis), -1, dtype=np.int64)
    first = np.searchsorted(alarms, dis - window_ns, side="left")
    first_ns = alarms[np.minimum(first, len(alarms) - 1)]
    detected = (first < len(alarms)) & (first_ns <= dis)
    return detected, np.where(detected, dis - first_ns, -1).astype(np.int64)


def _followed(alarms: I64, dis: I64, window_ns: int) -> B:
    """Per alarm: whether a disengagement follows within the window."""
    if not len(dis):
        return np.zeros(len(alarms), dtype=bool)
    nxt = np.searchsorted(dis, alarms, side="left")
    next_ns = dis[np.minimum(nxt, len(dis) - 1)]
    return np.asarray((nxt < len(dis)) & (next_ns - alarms <= window_ns), dtype=bool)
