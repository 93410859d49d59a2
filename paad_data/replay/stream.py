"""Stream one recording as the robot's onboard node would: keep the latest message of each
topic and, at each step of a fixed-rate clock in autonomous mode, build the model's inputs
with the extractor's own functions and run the model.

The step clock runs on receive time: a step at t sees the messages received at or before
t. Message times (for staleness and disengagements) follow the extraction config's stamp
source, through the same ``StampTracker`` as extraction. Steps are batched for the model;
results are those of step-by-step inference.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.align.stamps import StampTracker
from paad_data.config import CameraConfig, ExtractConfig
from paad_data.errors import EmptyRecordingError, TrainingError
from paad_data.recording import Message, header_stamp_ns, open_recording
from paad_data.recording.base import Recording
from paad_data.render.projection import render_path_image
from paad_data.replay.baseline import LidarBaseline, blocked_fraction
from paad_data.sample.decode import (
    camera_from_info,
    decode_image,
    field_value,
    lidar_ranges,
    plan_points,
)
from paad_data.sample.topics import resolve_camera_info, resolve_topics

log = logging.getLogger(__name__)

Predictor = Callable[[Mapping[str, npt.NDArray[Any]]], npt.ArrayLike]
"""Failure probabilities (B, T) for a batch of shard-like arrays: ``image``, ``path_image``,
``path_xy``, ``lidar`` and ``stamp_ns`` (the step times), B rows each."""
ProgressFn = Callable[[str, int, int], None]  # recording name, steps done, steps in all

_NS = 1_000_000_000
ROLES = ("camera", "lidar", "plan", "mode")
# Step status codes (index into STATUSES), as scores.csv spells them.
SCORED, MANUAL, NO_MODE, MISSING_INPUT, STALE_INPUT, BAD_INPUT = range(6)
STATUSES = ("scored", "manual", "no_mode", "missing_input", "stale_input", "bad_input")
# Drive mode of a step: -1 unknown (no mode message yet), 0 manual, 1 autonomous.
MODE_NAMES = {-1: "unknown", 0: "manual", 1: "autonomous"}


@dataclass
class Timing:
    """Seconds spent per phase over one recording, and the steps they served."""

    read_s: float = 0.0  # reading and deserialising messages
    decode_s: float = 0.0  # JPEG, LiDAR and plan to arrays
    render_s: float = 0.0  # the path image
    model_s: float = 0.0
    baseline_s: float = 0.0
    wall_s: float = 0.0  # everything, pacing excluded
    paced_s: float = 0.0  # slept to follow the recording's clock (--realtime)
    steps: int = 0
    scored: int = 0

    def add(self, other: Timing) -> None:
        for name in self.__dataclass_fields__:
            setattr(self, name, getattr(self, name) + getattr(other, name))

    def per_step_ms(self) -> dict[str, float]:
        """Milliseconds per scored step of each phase, and scored steps per second."""
        n = max(self.scored, 1)
        out = {k: 1000.0 * getattr(self, f"{k}_s") / n
               for k in ("read", "decode", "render", "model", "baseline", "wall")}
        out["steps_per_s"] = self.scored / self.wall_s if self.wall_s > 0 else math.inf
        return out


@dataclass
class Trace:
    """Every step of one recording: its time, drive mode, status and model outputs."""

    name: str
    path: Path
    start_ns: int
    end_ns: int
    tick_ns: npt.NDArray[np.int64]
    mode: npt.NDArray[np.int8]
    status: npt.NDArray[np.int8]
    probabilities: npt.NDArray[np.float32]  # (N, T), NaN where not scored
    blocked: npt.NDArray[np.float64]  # the LiDAR baseline's blocked fraction, NaN if none
    mode_ns: npt.NDArray[np.int64]  # every drive-mode message's time
    mode_auto: npt.NDArray[np.bool_]
    disengagements_ns: npt.NDArray[np.int64]
    disengagement_row: npt.NDArray[np.int64]  # the first step that saw each disengagement
    timing: Timing = field(default_factory=Timing)

    @property
    def scored(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self.status == SCORED)

    @property
    def autonomous(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self.mode == 1)


@dataclass
class StreamSettings:
    rate_hz: float = 10.0
    horizon: int = names.HORIZON
    batch_size: int = 32
    realtime: bool = False
    baseline: LidarBaseline | None = None


class Pacer:
    """Sleeps so that step times keep pace with the wall clock (``--realtime``)."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.clock = clock
        self.sleep = sleep
        self._origin: float | None = None

    def wait(self, offset_ns: int) -> float:
        """Wait until ``offset_ns`` after the first call; the seconds slept."""
        now = self.clock()
        if self._origin is None:
            self._origin = now
        delay = self._origin + offset_ns / _NS - now
        if delay > 0:
            self.sleep(delay)
            return delay
        return 0.0


@dataclass
class _Latest:
    time_ns: int
    msg: Any


@dataclass
class _Pending:
    rows: list[int] = field(default_factory=list)
    arrays: dict[str, list[Any]] = field(default_factory=dict)

    def add(self, row: int, **arrays: Any) -> None:
        self.rows.append(row)
        for key, value in arrays.items():
            self.arrays.setdefault(key, []).append(value)


class _Stepper:
    """The onboard node's state over one recording, and the steps it has taken."""

    def __init__(self, path: Path, rec: Recording, config: ExtractConfig, *,
                 predictor: Predictor, settings: StreamSettings, pacer: Pacer | None) -> None:
        self.path = path
        self.config = config
        self.predictor = predictor
        self.settings = settings
        self.pacer = pacer if settings.realtime else None
        info = rec.info
        self.start_ns, self.end_ns = info.start_ns, info.end_ns
        self.topics = resolve_topics(path, info, config)
        self.role_of = {rt.topic: role for role, rt in self.topics.items()}
        self.camera = _camera(path, rec, config)
        t = config.topics
        sources = {"camera": t.camera, "lidar": t.lidar, "plan": t.plan, "mode": t.mode}
        self.trackers = {role: StampTracker(c.stamp) for role, c in sources.items()}
        self.max_age_ns = {role: round(c.max_age_s * _NS) for role, c in sources.items()}
        self.latest: dict[str, _Latest] = {}
        self.auto: bool | None = None
        self.mode_ns: list[int] = []
        self.mode_auto: list[bool] = []
        self.disengagements: list[int] = []
        self.unseen: list[int] = []  # disengagements not yet seen by a step
        self.seen_at: list[int] = []
        self.tick_ns: list[int] = []
        self.mode: list[int] = []
        self.status: list[int] = []
        self.probs: dict[int, npt.NDArray[np.float32]] = {}
        self.blocked: dict[int, float] = {}
        self.pending = _Pending()
        self.timing = Timing()
        self._frame: tuple[Any, Any] | None = None  # (message, decoded frame)

    def on_message(self, message: Message) -> None:
        role = self.role_of[message.topic]
        stamp = self.trackers[role].time_ns(header_stamp_ns(message.msg), message.log_time_ns)
        if stamp is None:  # the same time as the topic's previous message: a duplicate
            return
        self.latest[role] = _Latest(stamp, message.msg)
        if role == "mode":
            mode = self.config.topics.mode
            auto = int(field_value(message.msg, mode.field, message.topic, self.path)) == \
                mode.autonomous_value
            if self.auto and not auto:
                self.disengagements.append(stamp)
                self.unseen.append(stamp)
            self.auto = auto
            self.mode_ns.append(stamp)
            self.mode_auto.append(auto)

    def step(self, tick_ns: int) -> None:
        row = len(self.tick_ns)
        if self.pacer is not None:
            self.timing.paced_s += self.pacer.wait(tick_ns - self.start_ns)
        self.tick_ns.append(tick_ns)
        self.seen_at.extend([row] * len(self.unseen))
        self.unseen.clear()
        self.mode.append(-1 if self.auto is None else int(self.auto))
        self.status.append(self._take(row, tick_ns))
        if len(self.pending.rows) >= (1 if self.pacer else self.settings.batch_size):
            self.flush()

    def _take(self, row: int, tick_ns: int) -> int:
        """The step's status; a scored step's inputs go to the pending batch."""
        if self.auto is None:
            return NO_MODE
        if not self.auto:
            return MANUAL
        inputs = {role: self.latest.get(role) for role in ("camera", "lidar", "plan")}
        if any(v is None for v in inputs.values()):
            return MISSING_INPUT
        if any(tick_ns - v.time_ns > self.max_age_ns[r] for r, v in inputs.items() if v):
            return STALE_INPUT
        started = time.perf_counter()
        cam, lidar = self.camera, self.config.topics.lidar
        image = self._image(inputs["camera"].msg)  # type: ignore[union-attr]
        scan = inputs["lidar"].msg  # type: ignore[union-attr]
        ranges, _ = lidar_ranges(scan, lidar.n_beams, lidar.on_wrong_beams == "resample")
        path_xy = plan_points(inputs["plan"].msg, cam.n_path_points)  # type: ignore[union-attr]
        decoded = time.perf_counter()
        self.timing.decode_s += decoded - started
        if image is None or ranges is None or path_xy is None:
            return BAD_INPUT
        path_image = render_path_image(path_xy, cam)
        rendered = time.perf_counter()
        self.timing.render_s += rendered - decoded
        if self.settings.baseline is not None:
            self.blocked[row] = _blocked(scan, ranges, self.settings.baseline)
            self.timing.baseline_s += time.perf_counter() - rendered
        self.pending.add(row, image=image, path_image=path_image, path_xy=path_xy,
                         lidar=ranges, stamp_ns=np.int64(tick_ns))
        return SCORED

    def _image(self, msg: Any) -> Any:
        """The frame of ``msg``, decoded once however many steps use it."""
        if self._frame is None or self._frame[0] is not msg:
            cam = self.camera
            self._frame = (msg, decode_image(msg, cam.width_px, cam.height_px))
        return self._frame[1]

    def flush(self) -> None:
        pending = self.pending
        if not pending.rows:
            return
        self.pending = _Pending()
        batch = {k: np.stack(v) for k, v in pending.arrays.items()}
        keys = {names.ARR_IMAGE: "image", names.ARR_PATH_IMAGE: "path_image",
                names.ARR_PATH_XY: "path_xy", names.ARR_LIDAR: "lidar", names.ARR_STAMP: "stamp_ns"}
        batch = {name: batch[key] for name, key in keys.items()}
        started = time.perf_counter()
        out = np.asarray(self.predictor(batch), dtype=np.float32)
        self.timing.model_s += time.perf_counter() - started
        want = (len(pending.rows), self.settings.horizon)
        if out.shape != want:
            raise TrainingError(f"{self.path}: the model gave outputs of shape {out.shape} for "
                                f"{want[0]} steps; expected {want}")
        for row, probs in zip(pending.rows, out, strict=True):
            self.probs[row] = probs

    def trace(self) -> Trace:
        n, horizon = len(self.tick_ns), self.settings.horizon
        probs = np.full((n, horizon), np.nan, dtype=np.float32)
        for row, p in self.probs.items():
            probs[row] = p
        blocked = np.full(n, np.nan)
        for row, value in self.blocked.items():
            blocked[row] = value
        status = np.asarray(self.status, dtype=np.int8)
        self.timing.steps, self.timing.scored = n, int((status == SCORED).sum())
        return Trace(
            name=self.path.name, path=self.path, start_ns=self.start_ns, end_ns=self.end_ns,
            tick_ns=np.asarray(self.tick_ns, dtype=np.int64),
            mode=np.asarray(self.mode, dtype=np.int8), status=status, probabilities=probs,
            blocked=blocked, mode_ns=np.asarray(self.mode_ns, dtype=np.int64),
            mode_auto=np.asarray(self.mode_auto, dtype=bool),
            disengagements_ns=np.asarray(self.disengagements, dtype=np.int64),
            disengagement_row=np.asarray(self.seen_at, dtype=np.int64), timing=self.timing,
        )


def _camera(path: Path, rec: Recording, config: ExtractConfig) -> CameraConfig:
    """The projection camera, from the recording's CameraInfo where the config asks."""
    camera = config.camera
    if camera.intrinsics != "camera-info":
        return camera
    found = resolve_camera_info(path, rec.info, config)
    for message in rec.messages([found.topic]):
        return camera_from_info(message.msg, camera)
    return camera


def _blocked(scan: Any, ranges: npt.NDArray[np.float32], baseline: LidarBaseline) -> float:
    """The blocked fraction of one scan; a resampled scan spreads its field of view over
    the new beam count."""
    n_orig = len(np.asarray(scan.ranges))
    increment = float(scan.angle_increment)
    if n_orig != len(ranges) and len(ranges) > 1:
        increment *= (n_orig - 1) / (len(ranges) - 1)
    return float(blocked_fraction(ranges[None], [float(scan.angle_min)], [increment],
                                  baseline)[0])


def step_times(start_ns: int, end_ns: int, rate_hz: float) -> Iterator[int]:
    """The step clock: from the first message on, every 1/rate_hz, until a step at or
    after the last message (so every message is seen by some step)."""
    period = _NS / rate_hz
    count = math.ceil(max(end_ns - start_ns, 0) / period) + 1
    for k in range(count):
        yield start_ns + round(k * period)


def stream_recording(
    path: Path, config: ExtractConfig, predictor: Predictor, settings: StreamSettings, *,
    msg_dirs: tuple[Path, ...] = (), pacer: Pacer | None = None,
    progress: ProgressFn | None = None,
) -> Trace:
    """Replay one recording through ``predictor``; every step's outcome, and the timing."""
    wall = time.perf_counter()
    with open_recording(path, msg_dirs) as rec:  # it logs its warnings itself
        if rec.info.message_count == 0:
            raise EmptyRecordingError(f"{path}: the recording holds no messages")
        stepper = _Stepper(path, rec, config, predictor=predictor, settings=settings,
                           pacer=(pacer or Pacer()) if settings.realtime else None)
        ticks = list(step_times(stepper.start_ns, stepper.end_ns, settings.rate_hz))
        k = 0
        messages = iter(rec.messages(list(stepper.role_of)))
        while True:
            started = time.perf_counter()
            message = next(messages, None)
            stepper.timing.read_s += time.perf_counter() - started
            if message is None:
                break
            while k < len(ticks) and ticks[k] < message.log_time_ns:
                stepper.step(ticks[k])
                k += 1
                if progress is not None and k % 50 == 0:
                    progress(path.name, k, len(ticks))
            stepper.on_message(message)
        for tick in ticks[k:]:
            stepper.step(tick)
        stepper.flush()
    if progress is not None:
        progress(path.name, len(ticks), len(ticks))
    trace = stepper.trace()
    trace.timing.wall_s = time.perf_counter() - wall - trace.timing.paced_s
    if not trace.disengagements_ns.size and not trace.autonomous.any():
        log.warning("%s: the robot is never in autonomous mode; nothing to score", path)
    return trace
