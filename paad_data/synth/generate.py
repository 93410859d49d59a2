"""Write synthetic recordings: the simulation, the sensors and a format writer, wired up.

Everything a recording holds is a pure function of (seed, day index, recording index,
minutes, knobs): random streams come from one ``SeedSequence`` and are consumed in message
order, so every format carries the same content.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import logging
import multiprocessing
import os
import shutil
import tempfile
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np
import numpy.typing as npt

from paad_data.errors import UsageError
from paad_data.synth import messages as m
from paad_data.synth.camera import CameraRenderer
from paad_data.synth.faults import Fault, FaultInjector, check_faults
from paad_data.synth.lidar import N_BEAMS, cast_scans
from paad_data.synth.robot import (
    CAMERA_EVERY,
    LIDAR_EVERY,
    MODE_EVERY,
    PLAN_EVERY,
    SIM_RATE_HZ,
    Drive,
    Occlusion,
    believed_pose,
    draw_occlusions,
    plan_xy,
    simulate,
)
from paad_data.synth.sidecar import build_truth, truth_path, write_truth
from paad_data.synth.world import Field, Knobs, build_field, day_style
from paad_data.synth.writers import FORMATS, SUFFIXES, open_writer

log = logging.getLogger(__name__)

I64 = npt.NDArray[np.int64]
FIRST_DAY = dt.date(2021, 6, 1)
FIELD_TZ = ZoneInfo("America/Chicago")
WORKDAY = (dt.time(9, 0), dt.time(17, 0))
SCAN_BLOCK = 24  # LiDAR scans cast together (0.6 s at 40 Hz: small arrays stay in cache)
FRAME_BLOCK = 30  # camera frames projected together (1 s at 30 Hz)
_EVERY = {m.CAMERA: CAMERA_EVERY, m.LIDAR: LIDAR_EVERY, m.PLAN: PLAN_EVERY, m.MODE: MODE_EVERY}
# Receive latency (log time minus stamp), milliseconds: low/high of a uniform draw.
_LATENCY_MS = {m.CAMERA: (30.0, 60.0), m.LIDAR: (2.0, 6.0), m.PLAN: (1.0, 4.0), m.MODE: (1.0, 3.0)}


def day_date(day_index: int) -> dt.date:
    """The calendar date of day ``day_index`` (2021-06-01 plus that many days)."""
    return FIRST_DAY + dt.timedelta(days=day_index)


def start_time_ns(
    seed: int, day_index: int, recording_index: int, recordings_per_day: int, minutes: float
) -> int:
    """A plausible local start time (09:00-17:00 America/Chicago) as UTC ns since the epoch.

    The working day is cut in ``recordings_per_day`` slots; each recording starts at a
    random minute of its own slot, so recordings of one day never overlap.
    """
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, day_index, 11])))
    day_s = 8 * 3600.0
    slot_s = max(day_s / recordings_per_day, minutes * 60.0 + 120.0)
    offsets = rng.uniform(0.0, max(slot_s - minutes * 60.0 - 60.0, 1.0), recordings_per_day)
    start = dt.datetime.combine(day_date(day_index), WORKDAY[0], tzinfo=FIELD_TZ)
    when = start + dt.timedelta(seconds=recording_index * slot_s + float(offsets[recording_index]))
    return round(when.timestamp()) * 1_000_000_000 + int(rng.integers(0, 1_000_000_000))


def recording_name(fmt: str, start_ns: int) -> str:
    """The name ROS tools would give: local start time, ``rosbag2_`` prefix for folders."""
    local = dt.datetime.fromtimestamp(start_ns / 1e9, tz=FIELD_TZ)
    if fmt in ("ros2", "ros2-mcap"):
        return local.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
    return local.strftime("%Y-%m-%d-%H-%M-%S") + SUFFIXES[fmt]


def write_recording(
    path: Path, *, fmt: str, seed: int, minutes: float, day_index: int = 0,
    start_ns: int | None = None, recording_index: int = 0, knobs: Knobs | None = None,
    faults: Sequence[Fault] = (),
) -> Path:
    """Write one recording at ``path`` (a file, or a folder for ROS2) and its sidecar;
    ``faults`` are injected into its streams and listed in the sidecar (``synth.faults``).

    The recording appears under its final name only once complete (it is written in a
    temporary folder beside it first). Returns ``path``.
    """
    _check(fmt, minutes)
    _check_faults(faults, minutes)
    knobs = knobs or Knobs()
    if path.exists() or truth_path(path).exists():
        raise UsageError(f"{path}: already exists; remove it or choose another output folder")
    if start_ns is None:
        start_ns = start_time_ns(seed, day_index, recording_index, recording_index + 1, minutes)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-synth-", dir=path.parent))
    try:
        truth = _write(tmp / path.name, fmt=fmt, seed=seed, minutes=minutes,
                       day_index=day_index, recording_index=recording_index,
                       start_ns=start_ns, knobs=knobs, faults=tuple(faults))
        write_truth(truth_path(tmp / path.name), truth)
        truth_path(tmp / path.name).replace(truth_path(path))
        (tmp / path.name).replace(path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def synthesize(
    out_dir: Path, *, days: int, recordings_per_day: int, minutes: float, fmt: str, seed: int,
    knobs: Knobs | None = None, workers: int | None = None, faults: Sequence[Fault] = (),
) -> list[Path]:
    """Write ``days`` x ``recordings_per_day`` recordings into ``out_dir``; their paths.

    Recordings are independent (each a pure function of its seed, day and index), so up to
    ``workers`` processes write them at once (default: one per CPU core when the total is
    over a minute of recording, else one); the files do not depend on ``workers``.
    ``faults`` go into every recording (``write_recording``).
    """
    _check(fmt, minutes)
    _check_faults(faults, minutes)
    if days < 1 or recordings_per_day < 1:
        raise UsageError(f"days={days}, recordings_per_day={recordings_per_day}: both must be >= 1")
    jobs = []
    for day in range(days):
        for rec in range(recordings_per_day):
            start = start_time_ns(seed, day, rec, recordings_per_day, minutes)
            path = out_dir / recording_name(fmt, start)
            if path.exists() or truth_path(path).exists():
                raise UsageError(f"{path}: already exists; remove it or choose another output "
                                 "folder")
            jobs.append(_Job(path, fmt, seed, minutes, day, start, rec, knobs, tuple(faults)))
    if workers is None:
        workers = _cores() if len(jobs) * minutes > 1.0 else 1
    workers = max(1, min(workers, len(jobs)))
    if workers == 1:
        written = []
        for job in jobs:
            written.append(_write_job(job))
            log.info("wrote %s", job.path)
        return written
    context = multiprocessing.get_context(_start_method())
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = [pool.submit(_write_job, job) for job in jobs]
        try:
            for job, future in zip(jobs, futures, strict=True):
                future.result()
                log.info("wrote %s", job.path)
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return [job.path for job in jobs]


@dataclasses.dataclass(frozen=True)
class _Job:
    """One recording of ``synthesize`` (picklable, for the worker processes)."""

    path: Path
    fmt: str
    seed: int
    minutes: float
    day_index: int
    start_ns: int
    recording_index: int
    knobs: Knobs | None
    faults: tuple[Fault, ...] = ()


def _write_job(job: _Job) -> Path:
    return write_recording(job.path, fmt=job.fmt, seed=job.seed, minutes=job.minutes,
                           day_index=job.day_index, start_ns=job.start_ns,
                           recording_index=job.recording_index, knobs=job.knobs,
                           faults=job.faults)


def _start_method() -> str:
    """fork when this process runs one thread: the workers start at once and a caller's
    script needs no ``if __name__ == "__main__"`` guard; spawn otherwise, as a fork copies
    other threads' locks (a progress bar's, a loader's) in whatever state they are."""
    if threading.active_count() == 1 and "fork" in multiprocessing.get_all_start_methods():
        return "fork"
    return "spawn"


def _cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _check(fmt: str, minutes: float) -> None:
    if fmt not in FORMATS:
        raise UsageError(f"format {fmt!r} is not one of {', '.join(FORMATS)}")
    if not minutes > 0 or minutes > 24 * 60:
        raise UsageError(f"minutes={minutes}: give a duration above 0 and up to a day")


def _n_ticks(minutes: float) -> int:
    """The simulation ticks of a recording of ``minutes``."""
    return max(round(minutes * 60 * SIM_RATE_HZ), MODE_EVERY)


def _check_faults(faults: Sequence[Fault], minutes: float) -> None:
    check_faults(faults, _n_ticks(minutes) / SIM_RATE_HZ, minutes)


def _write(
    path: Path, *, fmt: str, seed: int, minutes: float, day_index: int, recording_index: int,
    start_ns: int, knobs: Knobs, faults: tuple[Fault, ...] = (),
) -> dict[str, object]:
    streams = np.random.SeedSequence([seed, day_index, recording_index]).spawn(6)
    rng_field, rng_events, rng_noise, rng_occ, rng_cam, rng_sensor = (
        np.random.Generator(np.random.PCG64(s)) for s in streams
    )
    style = day_style(seed, day_index, knobs)
    n_ticks = _n_ticks(minutes)
    drive = simulate(n_ticks, style, knobs, rng_events, rng_noise)
    drive = dataclasses.replace(drive, occlusions=draw_occlusions(n_ticks, style, knobs, rng_occ))
    field = build_field(rng_field, float(drive.x_m.max()) + 1.0, style, knobs)
    camera = CameraRenderer(field, style, rng_cam, knobs.jpeg_quality, draft=knobs.draft_camera)
    tick_ns = start_ns + np.arange(n_ticks, dtype=np.int64) * 1_000_000_000 // SIM_RATE_HZ
    ticks = {role: np.arange(0, n_ticks, _EVERY[role], dtype=np.int64) for role in m.ROLES}
    logs = {role: _receive_times(tick_ns[ticks[role]], role, rng_sensor) for role in m.ROLES}
    order = _merge_order(logs)
    occ_at = _occlusion_lookup(drive.occlusions, n_ticks)
    scans = _ScanBlocks(field, drive, ticks[m.LIDAR], occ_at, rng_sensor)
    frames = _FrameBlocks(camera, drive, ticks[m.CAMERA], occ_at)
    injector = (FaultInjector(faults, start_ns, start_ns + n_ticks * 1_000_000_000 // SIM_RATE_HZ)
                if faults else None)
    with open_writer(path, fmt) as writer:
        for role_i, idx in order:
            role = m.ROLES[role_i]
            k = int(ticks[role][idx])
            payload: object
            if role == m.CAMERA:
                payload = frames.jpeg(idx)
            elif role == m.LIDAR:
                payload = scans.scan(idx)
            elif role == m.PLAN:
                payload = plan_xy(*believed_pose(drive, k))
            else:
                payload = int(drive.mode[k])
            stamp = int(tick_ns[k])
            if injector is not None:
                stamp, payload = injector.apply(role, stamp, payload)
            writer.write(m.Outgoing(role, idx, stamp, int(logs[role][idx]), payload))
    local = dt.datetime.fromtimestamp(start_ns / 1e9, tz=FIELD_TZ)
    truth = build_truth(
        name=path.name, fmt=fmt, seed=seed, day_index=day_index,
        recording_index=recording_index, day=local.date().isoformat(), start_ns=start_ns,
        duration_ns=n_ticks * 1_000_000_000 // SIM_RATE_HZ, tick_ns=tick_ns,
        mode_log_ns=logs[m.MODE], drive=drive, style=style, knobs=knobs,
        counts={role: len(ticks[role]) for role in m.ROLES},
    )
    if injector is not None:  # the key only where faults were asked for: the same sidecar else
        truth["faults"] = injector.truth(start_ns)
    return truth


class _ScanBlocks:
    """The LiDAR scans of a recording, cast ``SCAN_BLOCK`` at a time as the writer asks
    for them in order. The noise is drawn block by block from the sensor stream, so it is
    the same sequence of numbers as one draw per scan."""

    def __init__(self, field: Field, drive: Drive, ticks: I64,
                 occ_at: Callable[[int], list[tuple[Occlusion, float]]],
                 rng: np.random.Generator) -> None:
        self._field, self._drive, self._ticks = field, drive, ticks
        self._occ_at, self._rng = occ_at, rng
        self._start = 0
        self._block: npt.NDArray[np.float32] = np.zeros((0, N_BEAMS), np.float32)

    def scan(self, idx: int) -> npt.NDArray[np.float32]:
        """Scan ``idx`` (asked in increasing order)."""
        if not self._start <= idx < self._start + len(self._block):
            self._start = idx
            k = self._ticks[idx : idx + SCAN_BLOCK]
            noise = self._rng.normal(0.0, 0.008, (len(k), N_BEAMS))
            poses = np.stack([self._drive.x_m[k], self._drive.y_m[k], self._drive.psi_rad[k]],
                             axis=1)
            self._block = cast_scans(self._field, poses, noise=noise,
                                     occlusions=[self._occ_at(int(t)) for t in k.tolist()])
        return np.asarray(self._block[idx - self._start], dtype=np.float32)


class _FrameBlocks:
    """The camera's JPEG frames, rendered ``FRAME_BLOCK`` at a time as the writer asks for
    them in order (the renderer draws from no random stream: frames are pure)."""

    def __init__(self, camera: CameraRenderer, drive: Drive, ticks: I64,
                 occ_at: Callable[[int], list[tuple[Occlusion, float]]]) -> None:
        self._camera, self._drive, self._ticks, self._occ_at = camera, drive, ticks, occ_at
        self._start = 0
        self._block: list[npt.NDArray[np.uint8]] = []

    def jpeg(self, idx: int) -> npt.NDArray[np.uint8]:
        """JPEG bytes of frame ``idx`` (asked in increasing order)."""
        if not self._start <= idx < self._start + len(self._block):
            self._start = idx
            k = self._ticks[idx : idx + FRAME_BLOCK]
            poses = np.stack([self._drive.x_m[k], self._drive.y_m[k], self._drive.psi_rad[k]],
                             axis=1)
            images = self._camera.render_many(
                poses, range(idx, idx + len(k)), [self._occ_at(int(t)) for t in k.tolist()])
            self._block = [self._camera.encode(img) for img in images]
        return self._block[idx - self._start]


def _receive_times(stamps: I64, role: str, rng: np.random.Generator) -> I64:
    """Stamp plus a jittered latency, kept strictly increasing as a driver's queue is."""
    lo, hi = _LATENCY_MS[role]
    latency = (rng.uniform(lo, hi, len(stamps)) * 1e6).astype(np.int64)
    step = np.arange(len(stamps), dtype=np.int64)
    return np.asarray(np.maximum.accumulate(stamps + latency - step) + step, dtype=np.int64)


def _merge_order(logs: dict[str, I64]) -> list[tuple[int, int]]:
    """(role index, message index) of every message, in receive-time order."""
    times = np.concatenate([logs[r] for r in m.ROLES])
    role_of = np.concatenate([np.full(len(logs[r]), i) for i, r in enumerate(m.ROLES)])
    index = np.concatenate([np.arange(len(logs[r])) for r in m.ROLES])
    order = np.lexsort((role_of, times))
    return list(zip(role_of[order].tolist(), index[order].tolist(), strict=True))


def _occlusion_lookup(
    occlusions: list[Occlusion], n_ticks: int
) -> Callable[[int], list[tuple[Occlusion, float]]]:
    """A function tick -> [(occlusion, progress 0..1)] of the occlusions active then."""
    active: dict[int, list[int]] = {}
    for i, occ in enumerate(occlusions):
        for k in range(occ.start_tick, min(occ.end_tick, n_ticks)):
            active.setdefault(k, []).append(i)

    def at(k: int) -> list[tuple[Occlusion, float]]:
        found = []
        for i in active.get(k, ()):
            occ = occlusions[i]
            found.append((occ, (k - occ.start_tick) / max(occ.end_tick - occ.start_tick, 1)))
        return found

    return at
