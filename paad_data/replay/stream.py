"""Stream one recording as the robot's onboard node would: at each step of a fixed-rate
clock in autonomous mode, build the model's inputs and run the model.

The inputs are built by the sample stage (``paad_data.sample.builder``), the same code
that built the training shards: the same message reading, stamp tracking, selection rule
(``sampling.select`` of the model's dataset, unless overridden), staleness limits, frame
decoding and path drawing. So a step at an extraction tick gets exactly that sample's
arrays. Steps are batched for the model; results are those of step-by-step inference.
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
from paad_data.align import Sample, StreamingAligner
from paad_data.align import stream as align_stream
from paad_data.config import ExtractConfig
from paad_data.errors import EmptyRecordingError, TrainingError
from paad_data.recording import open_recording
from paad_data.replay.baseline import LidarBaseline, blocked_fraction
from paad_data.sample.builder import (
    MessageReader,
    SampleMaker,
    align_settings,
    job_of,
    resolve_camera,
)
from paad_data.sample.decode import scan_angles, scan_of
from paad_data.sample.topics import resolve_topics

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
    # What reading the recording warned of without stopping (truncation, damaged messages
    # skipped, ...): the recording's ``info.warnings`` after the whole of it was read.
    warnings: tuple[str, ...] = ()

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
    select: str | None = None  # the selection rule; None: the extraction config's
    ticks: tuple[int, ...] | None = None  # explicit step times; None: the rate_hz clock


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
class _Pending:
    rows: list[int] = field(default_factory=list)
    arrays: dict[str, list[Any]] = field(default_factory=dict)

    def add(self, row: int, **arrays: Any) -> None:
        self.rows.append(row)
        for key, value in arrays.items():
            self.arrays.setdefault(key, []).append(value)


_STATUS_CODES = {align_stream.NO_MODE: NO_MODE, align_stream.MANUAL: MANUAL,
                 align_stream.MISSING_INPUT: MISSING_INPUT,
                 align_stream.STALE_INPUT: STALE_INPUT}


class _Stepper:
    """The steps taken over one recording: each aligned tick (a sample, or why not) is
    one step; a sample's arrays are built by the sample maker and batched for the model."""

    def __init__(self, path: Path, config: ExtractConfig, maker: SampleMaker, *,
                 predictor: Predictor, settings: StreamSettings, pacer: Pacer | None,
                 start_ns: int) -> None:
        self.path = path
        self.config = config
        self.maker = maker
        self.predictor = predictor
        self.settings = settings
        self.pacer = pacer if settings.realtime else None
        self.start_ns = start_ns
        self.tick_ns: list[int] = []
        self.mode: list[int] = []
        self.status: list[int] = []
        self.probs: dict[int, npt.NDArray[np.float32]] = {}
        self.blocked: dict[int, float] = {}
        self.pending = _Pending()
        self.timing = Timing()

    def step(self, sample: Sample) -> None:
        row = len(self.tick_ns)
        if self.pacer is not None:
            self.timing.paced_s += self.pacer.wait(sample.tick_ns - self.start_ns)
        self.tick_ns.append(sample.tick_ns)
        mode = sample.inputs.get("mode")
        self.mode.append(-1 if mode is None else int(bool(mode)))
        self.status.append(self._take(row, sample))
        if len(self.pending.rows) >= (1 if self.pacer else self.settings.batch_size):
            self.flush()

    def _take(self, row: int, sample: Sample) -> int:
        """The step's status; a scored step's inputs go to the pending batch."""
        if sample.status is not None:
            return _STATUS_CODES[sample.status]
        started = time.perf_counter()
        render_before = self.maker.render_s
        job = job_of(sample, self.config)
        made, _ = self.maker.make(job)
        rendered = self.maker.render_s - render_before
        done = time.perf_counter()
        self.timing.decode_s += done - started - rendered
        self.timing.render_s += rendered
        if made is None:  # no frame of the step decodes
            return BAD_INPUT
        if self.settings.baseline is not None:
            scan = sample.inputs["lidar"]
            self.blocked[row] = _blocked(scan, made[names.ARR_LIDAR], self.settings.baseline)
            self.timing.baseline_s += time.perf_counter() - done
        self.pending.add(row, **{k: made[k] for k in _MODEL_ARRAYS})
        return SCORED

    def flush(self) -> None:
        pending = self.pending
        if not pending.rows:
            return
        self.pending = _Pending()
        batch = {k: np.stack(v) for k, v in pending.arrays.items()}
        started = time.perf_counter()
        out = np.asarray(self.predictor(batch), dtype=np.float32)
        self.timing.model_s += time.perf_counter() - started
        want = (len(pending.rows), self.settings.horizon)
        if out.shape != want:
            raise TrainingError(f"{self.path}: the model gave outputs of shape {out.shape} for "
                                f"{want[0]} steps; expected {want}")
        for row, probs in zip(pending.rows, out, strict=True):
            self.probs[row] = probs

    def trace(self, reader: MessageReader, end_ns: int) -> Trace:
        n, horizon = len(self.tick_ns), self.settings.horizon
        probs = np.full((n, horizon), np.nan, dtype=np.float32)
        for row, p in self.probs.items():
            probs[row] = p
        blocked = np.full(n, np.nan)
        for row, value in self.blocked.items():
            blocked[row] = value
        status = np.asarray(self.status, dtype=np.int8)
        ticks = np.asarray(self.tick_ns, dtype=np.int64)
        self.timing.steps, self.timing.scored = n, int((status == SCORED).sum())
        mode = reader.mode
        # A disengagement is seen by the first step at or after its message arrived.
        seen = np.searchsorted(ticks, np.asarray(mode.disengagements_received, np.int64))
        return Trace(
            name=self.path.name, path=self.path, start_ns=self.start_ns, end_ns=end_ns,
            tick_ns=ticks, mode=np.asarray(self.mode, dtype=np.int8), status=status,
            probabilities=probs, blocked=blocked,
            mode_ns=np.asarray(mode.times, dtype=np.int64),
            mode_auto=np.asarray(mode.auto, dtype=bool),
            disengagements_ns=np.asarray(mode.disengagements, dtype=np.int64),
            disengagement_row=np.minimum(seen, max(n - 1, 0)).astype(np.int64),
            timing=self.timing,
        )


_MODEL_ARRAYS = (names.ARR_IMAGE, names.ARR_PATH_IMAGE, names.ARR_PATH_XY, names.ARR_LIDAR,
                 names.ARR_STAMP)


def _blocked(scan: Any, ranges: npt.NDArray[np.float32], baseline: LidarBaseline) -> float:
    """The blocked fraction of one scan; a resampled scan spreads its field of view over
    the new beam count."""
    n_orig = len(np.asarray(scan_of(scan).ranges))
    angle_min, increment = scan_angles(scan)
    if n_orig != len(ranges) and len(ranges) > 1:
        increment *= (n_orig - 1) / (len(ranges) - 1)
    return float(blocked_fraction(ranges[None], [angle_min], [increment], baseline)[0])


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
        info = rec.info
        if info.message_count == 0:
            raise EmptyRecordingError(f"{path}: the recording holds no messages")
        topics = resolve_topics(path, info, config)
        reader = MessageReader(path, rec, config, topics)
        maker = SampleMaker(resolve_camera(path, rec, config))
        ticks = list(settings.ticks) if settings.ticks is not None else list(
            step_times(info.start_ns, info.end_ns, settings.rate_hz))
        aligner = StreamingAligner(
            align_settings(config, rate_hz=settings.rate_hz, select=settings.select,
                           keep_all=True, label=False), ticks=ticks)
        stepper = _Stepper(path, config, maker, predictor=predictor, settings=settings,
                           pacer=(pacer or Pacer()) if settings.realtime else None,
                           start_ns=ticks[0] if ticks else info.start_ns)
        read, push, step = reader.read, aligner.push, stepper.step
        messages = iter(rec.raw_messages(list(reader.role_of)))
        while True:
            started = time.perf_counter()
            raw = next(messages, None)
            got = None if raw is None else read(raw)
            stepper.timing.read_s += time.perf_counter() - started
            if raw is None:
                break
            if got is None:
                continue
            for sample in push(got[0], got[1], raw.log_time_ns, got[2]):
                step(sample)
                if progress is not None and len(stepper.tick_ns) % 50 == 0:
                    progress(path.name, len(stepper.tick_ns), len(ticks))
        for sample in aligner.finish():
            step(sample)
        stepper.flush()
        warnings = tuple(rec.info.warnings)
    if progress is not None:
        progress(path.name, len(ticks), len(ticks))
    trace = stepper.trace(reader, info.end_ns)
    trace.warnings = warnings
    trace.timing.wall_s = time.perf_counter() - wall - trace.timing.paced_s
    if not trace.disengagements_ns.size and not trace.autonomous.any():
        log.warning("%s: the robot is never in autonomous mode; nothing to score", path)
    return trace
