"""One datapoint, built one way: extraction (3 Hz ticks into shards), replay (a model
scored on a recording at any rate) and ``preview --at`` all build theirs here.

The steps, in order:

- ``resolve_topics`` and ``resolve_camera``: which topic plays which role, and the
  projection camera (the config's, or the recording's CameraInfo);
- ``MessageReader``: each raw message to what alignment keeps of it (its time from the
  ``StampTracker``, an undecoded frame, a checked scan, plan points, the drive mode as a
  bool), counting what it skips; ``ModeLog`` keeps the drive mode's history and its
  disengagements;
- ``align_settings``: the selection rule (``sampling.select``), the staleness limits and
  the tick rate, for ``paad_data.align.StreamingAligner``, which picks each tick's
  message per stream;
- ``job_of`` and ``SampleMaker``: a tick's chosen messages to the arrays the model reads
  (``image``, ``path_image``, ``path_xy``, ``lidar``), falling back to an earlier fresh
  frame when the chosen one does not decode.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.align import AlignSettings, Sample, StampTracker
from paad_data.align.stamps import DEFAULT_JUMP_NS
from paad_data.config import CameraConfig, ExtractConfig, OutputConfig, TopicConfig
from paad_data.errors import TopicError
from paad_data.recording.base import RawMessage, Recording
from paad_data.recording.raw import RawScan
from paad_data.render.projection import render_path_image
from paad_data.sample.decode import (
    RawReader,
    beam_count,
    camera_from_info,
    decode_compressed,
    decode_image,
    field_value,
    lidar_ranges,
    points_from_xy,
    scan_of,
)
from paad_data.sample.topics import RoleTopic, resolve_camera_info
from paad_data.store.frames import encode_frame, frame_decodes, frame_size, jpeg_warning

log = logging.getLogger(__name__)
U8 = npt.NDArray[np.uint8]
_NS = 1_000_000_000
ROLES = ("camera", "lidar", "plan", "mode")
_FALLBACK_TEXT = {"stamp_backwards": "go backwards",
                  "stamp_jump": f"jump more than {DEFAULT_JUMP_NS / _NS:g} s from the receive time"}


def resolve_camera(path: Path, rec: Recording, config: ExtractConfig) -> CameraConfig:
    """The projection camera: the config's, or with ``camera.intrinsics = "camera-info"``
    the focal length and centre of the recording's first CameraInfo."""
    camera = config.camera
    if camera.intrinsics != "camera-info":
        return camera
    found = resolve_camera_info(path, rec.info, config)
    for message in rec.messages([found.topic]):
        return camera_from_info(message.msg, camera)
    return camera


def align_settings(config: ExtractConfig, *, rate_hz: float | None = None,
                   select: str | None = None, keep_all: bool = False,
                   label: bool = True) -> AlignSettings:
    """What alignment needs from the config, in ns. ``rate_hz`` and ``select`` override
    the config's (replay at another rate or rule); ``keep_all`` hands on every tick with
    its status instead of dropping it; ``label=False`` skips the horizon labels."""
    t = config.topics
    ages: dict[str, TopicConfig] = {"camera": t.camera, "lidar": t.lidar, "plan": t.plan,
                                    "mode": t.mode}
    return AlignSettings(
        rate_hz=config.sampling.rate_hz if rate_hz is None else rate_hz,
        horizon=config.sampling.horizon,
        reaction_ns=round(config.sampling.reaction_s * _NS),
        max_age_ns={role: round(c.max_age_s * _NS) for role, c in ages.items()},
        lag_ns=DEFAULT_JUMP_NS,
        select=config.sampling.select if select is None else select,
        keep_all=keep_all,
        label=label,
    )


@dataclass
class ModeLog:
    """The drive mode as read so far: every message's time and mode, the time spent
    autonomous, and each disengagement (autonomous to manual) with its receive time."""

    times: list[int] = field(default_factory=list)
    auto: list[bool] = field(default_factory=list)
    autonomous_s: float = 0.0
    disengagements: list[int] = field(default_factory=list)
    disengagements_received: list[int] = field(default_factory=list)

    def add(self, time_ns: int, receive_ns: int, auto: bool) -> None:
        if self.auto and self.auto[-1]:
            self.autonomous_s += max(0, time_ns - self.times[-1]) / _NS
            if not auto:
                self.disengagements.append(time_ns)
                self.disengagements_received.append(receive_ns)
        self.times.append(time_ns)
        self.auto.append(auto)


class MessageReader:
    """Raw messages of the four roles to what alignment keeps of them.

    ``read`` gives ``(role, time_ns, payload)``, or None for a message skipped (counted
    in ``skips``: undecodable bytes, a duplicate time, a damaged plan, a scan of another
    beam count). Payloads: camera ``(time_ns, frame)`` with the frame undecoded, lidar a
    view with ``ranges`` and ``range_max``, plan ``(N, 2)`` float32 points, mode a bool
    (autonomous), also logged in ``mode``.
    """

    def __init__(self, path: Path, rec: Recording, config: ExtractConfig,
                 topics: dict[str, RoleTopic], skips: Counter[str] | None = None) -> None:
        self.path = path
        self.config = config
        self.topics = topics
        self.role_of = {rt.topic: role for role, rt in topics.items()}
        self.skips: Counter[str] = Counter() if skips is None else skips
        self.mode = ModeLog()
        t = config.topics
        sources = {"camera": t.camera.stamp, "lidar": t.lidar.stamp, "plan": t.plan.stamp,
                   "mode": t.mode.stamp}
        self.trackers = {role: StampTracker(src) for role, src in sources.items()}
        self._raw = RawReader(rec, config.camera.n_path_points)
        self._n_beams = t.lidar.n_beams
        # Per role, called with (header stamp, receive time, time or None for a
        # duplicate, view) for every message read: the recording-health monitor's hooks.
        self.observe: dict[str, Callable[[int, int, int | None, Any], None]] | None = None
        self.wrong_beams: Counter[int] = Counter()  # skipped scans' range counts

    def read(self, raw: RawMessage) -> tuple[str, int, Any] | None:
        role = self.role_of[raw.topic]
        got = self._raw.read(role, raw)
        if got is None:  # damaged bytes: skipped (the recording warns once per topic)
            self.skips["undecodable_message"] += 1
            return None
        stamp_ns, view = got
        tracker = self.trackers[role]
        had_fallback = tracker.fallback
        time_ns = tracker.time_ns(stamp_ns, raw.log_time_ns)
        if tracker.fallback is not had_fallback:
            self._fell_back(role, raw.topic, raw.log_time_ns, tracker)
        if self.observe is not None:
            self.observe[role](stamp_ns, raw.log_time_ns, time_ns, view)
        if time_ns is None:
            self.skips["duplicate_message"] += 1
            return None
        if role == "camera":
            return role, time_ns, (time_ns, view)
        if role == "lidar" and type(view) is RawScan and view.n_ranges == self._n_beams:
            return role, time_ns, view
        payload = self._payload(role, time_ns, raw.log_time_ns, view)
        return None if payload is None else (role, time_ns, payload)

    def _fell_back(self, role: str, topic: str, receive_ns: int, tracker: StampTracker
                   ) -> None:
        assert tracker.fallback is not None
        self.skips[f"{role}_{tracker.fallback}"] += 1
        log.warning("%s: topic %s: header stamps %s at %d ns; using receive times from here",
                    self.path, topic, _FALLBACK_TEXT[tracker.fallback], receive_ns)

    def _payload(self, role: str, time_ns: int, receive_ns: int, view: Any) -> Any:
        t = self.config.topics
        if role == "lidar":
            if beam_count(view) != t.lidar.n_beams:
                if t.lidar.on_wrong_beams != "resample":
                    self.skips["wrong_beam_count"] += 1
                    self.wrong_beams[beam_count(view)] += 1
                    return None
                self.skips["resampled_beams"] += 1
            return view
        if role == "plan":
            points = points_from_xy(view[0], view[1], self.config.camera.n_path_points)
            if points is None:
                self.skips["damaged_plan"] += 1
            return points
        topic = self.topics["mode"].topic
        value = field_value(view, t.mode.field, topic, self.path)
        try:
            auto = int(value) == t.mode.autonomous_value
        except (TypeError, ValueError):
            raise TopicError(
                f"{self.path}: topic {topic}: topics.mode.field {t.mode.field!r} holds "
                f"{value!r} ({type(value).__name__}), not a drive mode number; set "
                "topics.mode.field to the integer field that says autonomous or manual"
            ) from None
        self.mode.add(time_ns, receive_ns, auto)
        return auto


class RawFrame(NamedTuple):
    """A raw ``sensor_msgs/Image``, as ``decode_image`` reads it (picklable)."""

    encoding: str
    height: int
    width: int
    step: int
    data: bytes
    is_bigendian: int = 0


@dataclass(frozen=True)
class Job:
    """One sample's inputs: its tick, labels, camera frames (the chosen one first, then
    its fresh fallbacks: ``(time_ns, frame)``, a frame being JPEG/PNG bytes or a raw
    Image), plan points and LiDAR ranges (None: not finite, stored as NaN)."""

    tick_ns: int
    label: npt.NDArray[np.uint8]
    frames: tuple[tuple[int, Any], ...]
    plan: npt.NDArray[np.float32]
    ranges: npt.NDArray[np.float32] | None


def read_drive_mode(path: Path, rec: Recording, config: ExtractConfig, topic: str) -> ModeLog:
    """The drive mode of a whole recording, read as extraction reads it (stamps, field,
    autonomous value), without the other streams."""
    info = rec.info.topics.get(topic)
    reader = MessageReader(path, rec, config,
                           {"mode": RoleTopic(topic, info.msgtype if info else "")})
    for raw in rec.raw_messages([topic]):
        reader.read(raw)
    return reader.mode


def job_of(sample: Sample, config: ExtractConfig, *, portable: bool = False) -> Job:
    """A tick's chosen messages as the sample maker takes them; ``portable``: frames as
    bytes (or ``RawFrame``), to pickle to the helper process."""
    lidar = config.topics.lidar
    ranges, _ = lidar_ranges(scan_of(sample.inputs["lidar"]), lidar.n_beams,
                             lidar.on_wrong_beams == "resample")
    frames = (sample.inputs["camera"], *sample.camera_fallbacks)
    if portable:
        frames = tuple((t, portable_frame(frame)) for t, frame in frames)
    return Job(sample.tick_ns, sample.label, frames, sample.inputs["plan"], ranges)


class SampleMaker:
    """Job to row. Remembers the frames that failed, so a later sample that falls back on
    one does not try it again (and it is reported once).

    The row's ``image`` is the decoded RGB frame, unless ``output.image`` is ``"source"``:
    then it is the frame's JPEG/PNG file, the source bytes as they are where the frame is
    a JPEG/PNG at the camera's size that decodes (checked at 1/8 scale, without a full
    decode), else the frame decoded, resized and encoded once (``output.image_reencode``
    at ``output.jpeg_quality``). A JPEG that libjpeg decodes only with a warning (damaged,
    grey where data is missing) is stored as a PNG of cv2's pixels instead, so that no
    reader of the dataset makes libjpeg print again; ``damaged`` lists those frames.
    Without ``output`` (replay, ``preview --at``): decoded.
    """

    def __init__(self, camera: CameraConfig, output: OutputConfig | None = None) -> None:
        self.camera = camera
        self._source = output is not None and output.image == "source"
        self._output = output
        self._bad: set[int] = set()
        self._last: tuple[int, Any] | None = None  # the last frame decoded, by its time
        self.render_s = 0.0  # seconds spent drawing path images
        # Frames kept that libjpeg decodes with a warning, stored as PNG (source output):
        # (time_ns, the warning), in the order found.
        self.damaged: list[tuple[int, str]] = []

    def make(self, job: Job) -> tuple[dict[str, Any] | None, list[int]]:
        """The row for the writer (None when no frame decodes) and the newly bad frames."""
        cam = self.camera
        bad: list[int] = []
        for time_ns, frame in job.frames:
            if time_ns in self._bad:
                continue
            image = self._decode(time_ns, frame)
            if image is not None:
                started = time.perf_counter()
                path_image = render_path_image(job.plan, cam)
                self.render_s += time.perf_counter() - started
                return {
                    names.ARR_IMAGE: image,
                    names.ARR_PATH_IMAGE: path_image,
                    names.ARR_PATH_XY: job.plan,
                    names.ARR_LIDAR: job.ranges if job.ranges is not None else np.nan,
                    names.ARR_LABEL: job.label,
                    names.ARR_STAMP: np.int64(job.tick_ns),
                }, bad
            self._bad.add(time_ns)
            bad.append(time_ns)
        return None, bad

    def _decode(self, time_ns: int, frame: Any) -> Any:
        """The frame as the row stores it (decoded, or its file), once however many
        consecutive samples use it; None where it does not decode."""
        last = self._last
        if last is not None and last[0] == time_ns:
            return last[1]
        cam = self.camera
        image: Any
        if self._source and isinstance(frame, bytes | memoryview) and frame_size(frame) == (
                cam.width_px, cam.height_px):
            warning = jpeg_warning(frame)
            if warning is None:  # not a JPEG simplejpeg reads: cv2 decides
                image = bytes(frame) if frame_decodes(frame) else None
            elif not warning:  # a clean JPEG
                image = bytes(frame)
            else:  # damaged but readable: cv2's pixels, stored losslessly, read silently
                rgb = decode_compressed(frame, cam.width_px, cam.height_px)
                image = None if rgb is None else encode_frame(rgb, "png")
                if image is not None:
                    self.damaged.append((time_ns, warning))
        else:
            if isinstance(frame, bytes | memoryview):
                image = decode_compressed(frame, cam.width_px, cam.height_px)
            else:
                image = decode_image(frame, cam.width_px, cam.height_px)
            if image is not None and self._source:
                assert self._output is not None
                image = encode_frame(image, self._output.image_reencode,
                                     self._output.jpeg_quality)
        if image is not None:
            self._last = (time_ns, image)
        return image


def portable_frame(frame: Any) -> Any:
    """A frame as the helper process can receive it: bytes, or a ``RawFrame``."""
    if isinstance(frame, bytes):
        return frame
    if isinstance(frame, memoryview):
        return frame.tobytes()
    encoding = getattr(frame, "encoding", None)
    if encoding is None:  # a decoded CompressedImage
        return np.ascontiguousarray(frame.data, dtype=np.uint8).tobytes()
    return RawFrame(str(encoding), int(frame.height), int(frame.width), int(frame.step),
                    np.ascontiguousarray(frame.data, dtype=np.uint8).tobytes(),
                    int(getattr(frame, "is_bigendian", 0) or 0))
