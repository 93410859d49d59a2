"""The robot, its MPC plan and its failures, simulated on a 120 Hz grid.

The robot perceives its lateral offset with an error ``e`` and plans a path from where it
thinks it is back to where it thinks the lane centre is, then follows that plan (pure
pursuit). A small error makes it wander; a *perception error* (a slowly growing ``e``)
bends the plan towards a row, and the robot follows it into the plants: a failure, once
its side reaches the stems. A human disengages after a reaction time, puts the robot back
on the centre line in manual mode, and re-engages. A *near miss* is an error that grows
and fades before the robot reaches the plants. Occlusions are drawn apart: they change
what the sensors see, never where the robot goes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from paad_data.synth.world import DayStyle, Knobs

F64 = npt.NDArray[np.float64]
I8 = npt.NDArray[np.int8]

SIM_RATE_HZ = 120
CAMERA_EVERY = 4  # 30 Hz
LIDAR_EVERY = 3  # 40 Hz
PLAN_EVERY = 12  # 10 Hz
MODE_EVERY = 12  # 10 Hz
AUTONOMOUS = 2
MANUAL = 1

PLAN_POINTS = 19
PLAN_STEP_M = 0.2
PLAN_BLEND_M = 2.0  # the plan rejoins the (believed) centre line this far ahead
LOOKAHEAD_M = 0.6
TURN_LAG_S = 0.3
FAIL_TURN_RAD_S = (0.07, 0.12)  # how fast a failing perception's row direction turns
FAIL_OFFSET_M = 0.22  # robot half-width 0.16 m: its side is in the stems
MAX_CURVATURE = 3.0
_DT = 1.0 / SIM_RATE_HZ


@dataclass(frozen=True)
class Failure:
    """A perception error that drove the robot into a row. Times are sim ticks."""

    cause_tick: int  # the error starts growing: the plan begins to bend
    onset_tick: int  # the robot's side reaches the stems
    disengage_tick: int | None  # drive mode turns manual (a mode-message tick); None: after the end
    reengage_tick: int | None  # drive mode turns autonomous again; None: after the end
    side: str  # "left" or "right": the row it went into
    turn_rad_s: float  # how fast the perceived row direction turned


@dataclass(frozen=True)
class NearMiss:
    """A perception error that bent the plan and faded before the robot hit anything."""

    start_tick: int
    end_tick: int
    side: str
    max_offset_m: float


@dataclass(frozen=True)
class Occlusion:
    """A leaf over the lens and/or a plant right at the LiDAR: seen, but no failure."""

    start_tick: int
    end_tick: int
    kind: str  # "camera", "lidar" or "both"
    side: float  # -1 right, +1 left: where the leaf comes from
    coverage: float  # camera: fraction of the image covered at the peak
    bearing_rad: float  # LiDAR: centre of the blocked sector (0 = straight ahead)
    width_rad: float  # LiDAR: width of the blocked sector


@dataclass(frozen=True)
class Drive:
    """The robot's state at every sim tick, and what happened."""

    x_m: F64
    y_m: F64
    psi_rad: F64
    v_mps: F64
    belief_error_m: F64  # believed minus true lateral offset
    belief_heading_error_rad: F64  # true minus believed heading
    mode: I8
    failures: list[Failure] = field(default_factory=list)
    near_misses: list[NearMiss] = field(default_factory=list)
    occlusions: list[Occlusion] = field(default_factory=list)


def believed_pose(drive: Drive, k: int) -> tuple[float, float]:
    """(lateral offset, heading) the robot believes it has at tick ``k``: the plan's input."""
    return (float(drive.y_m[k] + drive.belief_error_m[k]),
            float(drive.psi_rad[k] - drive.belief_heading_error_rad[k]))


def plan_xy(y_belief_m: float, psi_rad: float) -> F64:
    """The MPC plan ``(19, 3)`` as (x, y, yaw) in the robot frame, points 0.2 m apart.

    The plan leaves the robot along its heading and rejoins the centre line the robot
    believes in (at lateral offset ``-y_belief_m`` from itself) ``PLAN_BLEND_M`` ahead.
    """
    s = _PLAN_S
    # Believed lateral position along the plan: a cubic from (y0, slope tan psi) to (0, 0).
    slope = math.tan(max(-1.2, min(1.2, psi_rad)))
    lat = y_belief_m * _PLAN_H00 + PLAN_BLEND_M * slope * _PLAN_H10
    d_x, d_y = s, lat - y_belief_m
    c, sn = math.cos(psi_rad), math.sin(psi_rad)
    xr = c * d_x + sn * d_y
    yr = -sn * d_x + c * d_y
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xr), np.diff(yr)))])
    want = _PLAN_WANT
    px = np.interp(want, arc, xr)
    py = np.interp(want, arc, yr)
    yaw = np.arctan2(np.interp(_PLAN_WANT_EPS, arc, yr) - py,
                     np.interp(_PLAN_WANT_EPS, arc, xr) - px)
    return np.stack([px, py, yaw], axis=1)


# What every plan shares, computed once: the arc parameter of its 96 samples and their
# cubic Hermite basis h00, h10, and the arc lengths of its points (and 1 cm beyond each,
# for the yaw).
_PLAN_S = np.linspace(0.0, PLAN_STEP_M * (PLAN_POINTS + 2), 96)
_TAU = np.clip(_PLAN_S / PLAN_BLEND_M, 0.0, 1.0)
_PLAN_H00 = 2 * _TAU**3 - 3 * _TAU**2 + 1
_PLAN_H10 = _TAU**3 - 2 * _TAU**2 + _TAU
_PLAN_WANT = PLAN_STEP_M * np.arange(1, PLAN_POINTS + 1)
_PLAN_WANT_EPS = _PLAN_WANT + 0.01
for _a in (_PLAN_S, _PLAN_H00, _PLAN_H10, _PLAN_WANT, _PLAN_WANT_EPS):
    _a.flags.writeable = False


def _lookahead_curvature(y_belief: float, psi: float) -> float:
    """Pure-pursuit curvature towards the plan point ``LOOKAHEAD_M`` ahead (scalar maths)."""
    tau = min(LOOKAHEAD_M / PLAN_BLEND_M, 1.0)
    slope = math.tan(max(-1.2, min(1.2, psi)))
    lat = y_belief * (2 * tau**3 - 3 * tau**2 + 1) + PLAN_BLEND_M * slope * (
        tau**3 - 2 * tau**2 + tau
    )
    d_x, d_y = LOOKAHEAD_M, lat - y_belief
    c, sn = math.cos(psi), math.sin(psi)
    xr, yr = c * d_x + sn * d_y, -sn * d_x + c * d_y
    kappa = 2.0 * yr / (xr * xr + yr * yr)
    return max(-MAX_CURVATURE, min(MAX_CURVATURE, kappa))


def _smooth(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def _next_mode_tick(k: int) -> int:
    return -(-k // MODE_EVERY) * MODE_EVERY


@dataclass
class _Event:
    kind: str  # "failure" or "near"
    start: int
    sign: float
    peak: float
    up: int
    hold: int
    down: int  # 0 for a failure: the error stays until the human takes over
    max_offset: float = 0.0

    def heading_error(self, k: int) -> float:
        """A failing perception sees the rows turned: eases in over ``up`` ticks, then keeps
        turning at ``peak`` rad/s, so the believed centre line swings into a row."""
        if self.kind != "failure":
            return 0.0
        t = k - self.start
        ease = min(t, self.up) ** 2 / (2 * self.up) + max(t - self.up, 0)
        return self.sign * self.peak * ease / SIM_RATE_HZ

    def lock(self, k: int) -> float:
        """How much of its true offset a failing perception misses (it locks onto the
        wrong line, so it believes it is nearly centred)."""
        if self.kind != "failure":
            return 0.0
        return 0.7 * min((k - self.start) / self.up, 1.0)

    def error(self, k: int) -> float:
        """Lateral belief error of a near miss, in metres (0 for a failure)."""
        t = k - self.start
        if self.kind == "failure":
            return 0.0
        if t < self.up:
            return self.sign * self.peak * _smooth(t / self.up)
        if t < self.up + self.hold:
            return self.sign * self.peak
        return self.sign * self.peak * (1.0 - _smooth((t - self.up - self.hold) / self.down))

    def done(self, k: int) -> bool:
        return self.kind == "near" and k - self.start >= self.up + self.hold + self.down


def simulate(  # noqa: PLR0915 (one state machine, easiest read in one loop)
    n_ticks: int, style: DayStyle, knobs: Knobs, rng_events: np.random.Generator,
    rng_noise: np.random.Generator,
) -> Drive:
    """Drive ``n_ticks`` sim ticks: the state arrays and the failure/near-miss/occlusion log."""
    w = style.weediness
    rate_fail = (0.4 + 1.2 * w) / knobs.failure_every_s if knobs.failures else 0.0
    rate_near = (0.6 + 0.8 * w) / knobs.near_miss_every_s
    rate_all = rate_fail + rate_near
    # Perception noise: an Ornstein-Uhlenbeck process (sd 2 cm, 1.5 s), and wheel slip.
    tau_ticks = 1.5 * SIM_RATE_HZ
    a = math.exp(-1.0 / tau_ticks)
    kicks = rng_noise.normal(0.0, 0.02 * math.sqrt(1 - a * a), n_ticks)
    slip = rng_noise.normal(0.0, 0.0015, n_ticks)
    out = {name: np.zeros(n_ticks) for name in ("x", "y", "psi", "v", "e", "e_psi")}
    mode = np.full(n_ticks, AUTONOMOUS, dtype=np.int8)
    failures: list[Failure] = []
    near: list[NearMiss] = []
    x, y, psi, v, noise, omega = 0.0, 0.0, 0.0, knobs.speed_mps, 0.0, 0.0
    phase = "auto"
    event: _Event | None = None
    next_event = _gap(rng_events, rate_all, 0)
    onset = disengage = reengage = 0
    y0 = psi0 = 0.0
    for k in range(n_ticks):
        noise = a * noise + kicks[k]
        if phase == "auto" and event is None and next_event <= k < n_ticks - 8 * SIM_RATE_HZ:
            event = _draw_event(rng_events, k, rate_fail / rate_all if rate_all else 0.0)
        e = noise + (event.error(k) - event.lock(k) * y if event is not None else 0.0)
        e_psi = event.heading_error(k) if event is not None else 0.0
        if phase in ("auto", "stuck"):
            kappa = _lookahead_curvature(y + e, psi - e_psi)
            target_v = knobs.speed_mps if phase == "auto" else 0.0
            v += (target_v - v) * _DT / (0.8 if phase == "auto" else 0.25)
            # Skid steering turns with a lag: the plan runs ahead of the robot's heading.
            omega += (v * kappa - omega) * _DT / TURN_LAG_S
            psi += omega * _DT + slip[k]
            x += v * math.cos(psi) * _DT
            y += v * math.sin(psi) * _DT
            if event is not None:
                event.max_offset = max(event.max_offset, abs(y))
            if phase == "auto" and abs(y) >= FAIL_OFFSET_M:
                phase, onset = "stuck", k
                reaction = rng_events.uniform(*knobs.reaction_s)
                disengage = _next_mode_tick(k + round(reaction * SIM_RATE_HZ))
            if phase == "stuck":
                y = math.copysign(min(abs(y), FAIL_OFFSET_M + 0.06), y)
                if k >= disengage:
                    phase, y0, psi0 = "manual", y, psi
                    span = rng_events.uniform(*knobs.reposition_s)
                    reengage = _next_mode_tick(k + round(span * SIM_RATE_HZ))
        if phase == "manual":
            mode[k] = MANUAL
            s = _smooth((k - disengage) / max(reengage - disengage, 1))
            y, psi, v, omega = y0 * (1 - s), psi0 * (1 - s), 0.15, 0.0
            x += v * _DT
            if k + 1 >= reengage:
                # A re-engagement due at the very end of the recording never happens in it.
                failures.append(_failure(event, onset, disengage,
                                         reengage if reengage < n_ticks else None, y0))
                phase, event = "auto", None
                next_event = k + _gap(rng_events, rate_all, 0)
        if phase == "auto" and event is not None and event.done(k):
            near.append(NearMiss(event.start, k, _side(event.sign), event.max_offset))
            event = None
            next_event = _gap(rng_events, rate_all, k)
        out["x"][k], out["y"][k], out["psi"][k], out["v"][k], out["e"][k] = x, y, psi, v, e
        out["e_psi"][k] = e_psi
    if phase == "stuck":  # the recording ends before the human takes over
        failures.append(_failure(event, onset, None, None, y))
    elif phase == "manual":
        failures.append(_failure(event, onset, disengage, None, y0))
    return Drive(out["x"], out["y"], out["psi"], out["v"], out["e"], out["e_psi"], mode,
                 failures, near)


def _failure(
    event: _Event | None, onset: int, disengage: int | None, reengage: int | None, y: float
) -> Failure:
    start = event.start if event is not None else onset
    peak = event.peak if event is not None else 0.0
    return Failure(start, onset, disengage, reengage, "left" if y > 0 else "right", peak)


def _side(sign: float) -> str:
    # A positive error makes the robot believe it is left of where it is: it steers right.
    return "right" if sign > 0 else "left"


def _gap(rng: np.random.Generator, rate_per_s: float, now: int) -> int:
    """Ticks until the next event: at least 4 s, then exponential with the event rate."""
    if rate_per_s <= 0:
        return 1 << 62
    return now + round((4.0 + rng.exponential(1.0 / rate_per_s)) * SIM_RATE_HZ)


def _draw_event(rng: np.random.Generator, k: int, p_failure: float) -> _Event:
    sign = float(rng.choice([-1.0, 1.0]))
    hz = SIM_RATE_HZ
    if rng.random() < p_failure:
        return _Event("failure", k, sign, float(rng.uniform(*FAIL_TURN_RAD_S)),
                      round(rng.uniform(1.0, 2.0) * hz), 0, 0)
    return _Event("near", k, sign, float(rng.uniform(0.1, 0.2)),
                  round(rng.uniform(1.5, 3.0) * hz), round(rng.uniform(0.0, 1.0) * hz),
                  round(rng.uniform(1.5, 3.0) * hz))


def draw_occlusions(
    n_ticks: int, style: DayStyle, knobs: Knobs, rng: np.random.Generator
) -> list[Occlusion]:
    """Occlusion intervals over the whole recording; weedier days have more."""
    rate = (0.4 + 1.2 * style.weediness) / knobs.occlusion_every_s
    found: list[Occlusion] = []
    t = rng.exponential(1.0 / rate) + 2.0
    while True:
        start = round(t * SIM_RATE_HZ)
        length = round(rng.uniform(0.6, 3.0) * SIM_RATE_HZ)
        if start + length >= n_ticks:
            return found
        kind = str(rng.choice(["camera", "lidar", "both"], p=[0.35, 0.35, 0.3]))
        found.append(Occlusion(
            start, start + length, kind, float(rng.choice([-1.0, 1.0])),
            float(rng.uniform(0.3, 0.8)), float(rng.uniform(-1.0, 1.0)),
            float(rng.uniform(0.5, 2.2)),
        ))
        t = (start + length) / SIM_RATE_HZ + 1.0 + rng.exponential(1.0 / rate)
