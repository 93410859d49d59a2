"""The onboard node's core, without ROS: serialised messages of the four topics in (as a
ROS subscriber receives them), one result per step of a 10 Hz clock out: the failure
probabilities, the score, the alarm, and the disengagements the step was the first to see.

Each step's inputs are built by the sample stage exactly as replay builds them
(``paad_data.sample.builder``: ``MessageReader``, ``align_settings``, the
``StreamingAligner`` with ``keep_all``, ``job_of``, ``SampleMaker``), and the model is an
ONNX export run by onnxruntime, so a step of the node equals replay's step at that time.
The node imports no torch.

The clock: steps at ``start + k / rate_hz`` from the first message received (or a given
``start_ns``). A step is final once a message received after it arrives (with the
``receive`` rule, the default here: what the node holds at the step), or a second of
receive time after it with the ``stamp`` rule, which waits for late stamps as extraction
does. Its result comes out of the ``push`` of that message, a few ms late at the
topics' rates (LiDAR at 40 Hz).
"""

from __future__ import annotations

import importlib
import math
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.align import Sample, StreamingAligner
from paad_data.align import stream as align_stream
from paad_data.config import CAMERA_TYPES, LIDAR_TYPES, MODE_TYPES, PLAN_TYPES, ExtractConfig
from paad_data.errors import MissingExtraError, PaadError, UsageError
from paad_data.recording.base import RawMessage
from paad_data.recording.reader import RecordingReader, TopicSpec, has_standard_header
from paad_data.recording.types import ENC_CDR, ENC_ROS1, normalize_msgtype
from paad_data.replay.alarms import AlarmRule, score_weights
from paad_data.sample.builder import MessageReader, SampleMaker, align_settings, job_of
from paad_data.sample.topics import resolve_topics

_NS = 1_000_000_000
ModelFn = Callable[[Mapping[str, npt.NDArray[Any]]], npt.ArrayLike]
# The step statuses, as replay's scores.csv spells them.
_STATUS = {align_stream.NO_MODE: "no_mode", align_stream.MANUAL: "manual",
           align_stream.MISSING_INPUT: "missing_input",
           align_stream.STALE_INPUT: "stale_input"}
DEFAULT_TYPES = {"camera": CAMERA_TYPES[0], "lidar": LIDAR_TYPES[0], "plan": PLAN_TYPES[0],
                 "mode": MODE_TYPES[0]}


class StepClock(Sequence[int]):
    """The endless step clock ``start_ns + round(k * 1e9 / rate_hz)``, as replay's
    ``step_times`` counts it, for the aligner's ``ticks``."""

    def __init__(self, start_ns: int, rate_hz: float) -> None:
        self.start_ns = int(start_ns)
        self.period = _NS / rate_hz
        self._len = int(2**62 // self.period)

    def __len__(self) -> int:
        return self._len

    @overload
    def __getitem__(self, k: int) -> int: ...

    @overload
    def __getitem__(self, k: slice) -> Sequence[int]: ...

    def __getitem__(self, k: int | slice) -> int | Sequence[int]:
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(self._len))]
        if k < 0:
            k += self._len
        if not 0 <= k < self._len:
            raise IndexError(k)
        return self.start_ns + round(k * self.period)


class LiveSource(RecordingReader):
    """A running robot's topics as the sample stage reads a recording's: each topic's
    type resolved as for recordings (rosbags' standard types, paad-data's schemas/msg,
    ``msg_dirs``), serialised messages decoded on demand."""

    format_name = "live"

    def __init__(self, types: Mapping[str, str], encoding: str, msg_dirs: Sequence[Path] = (),
                 name: str = "onboard") -> None:
        if encoding not in (ENC_ROS1, ENC_CDR):
            raise UsageError(f"encoding {encoding!r}: use ros1 (ROS 1) or cdr (ROS 2)")
        super().__init__(Path(name), msg_dirs)
        self.encoding = encoding
        for topic, msgtype in types.items():
            self._specs[topic] = TopicSpec(normalize_msgtype(msgtype), 1, None, encoding)
        self._header: dict[str, bool] = {}

    def _raw(self, topics: Any) -> Iterator[RawMessage]:  # noqa: ARG002 - nothing stored
        return iter(())

    def raw(self, topic: str, receive_ns: int, data: bytes | memoryview) -> RawMessage:
        """One received message as the recording back ends hand it on."""
        spec = self._specs[topic]
        header = self._header.get(topic)
        if header is None:
            header = self._header[topic] = has_standard_header(
                self._topic_store(topic), spec.msgtype, spec.encoding)
        return RawMessage(topic, receive_ns, data, spec.msgtype, spec.encoding, header)


@dataclass(frozen=True)
class StepResult:
    """One step of the node: its time, status (as replay's scores.csv), drive mode, the
    T probabilities and score (None and NaN unless scored), the alarm, and the times of
    the disengagements this step is the first to see."""

    tick_ns: int
    status: str
    mode: str
    probabilities: npt.NDArray[np.float32] | None
    score: float
    alarm: bool
    disengagements_ns: tuple[int, ...] = ()

    @property
    def scored(self) -> bool:
        return self.status == "scored"


class MissingRosError(MissingExtraError):
    """A ROS client library (rospy, rclpy) that does not import: no ROS environment."""

    def __init__(self, module: str, ros: str) -> None:
        PaadError.__init__(
            self, f"{module} is not importable: the node runs in a {ros} environment; source "
            f"its setup (e.g. /opt/ros/<distro>/setup.bash) and that of the workspace that "
            "builds fpn_msgs, then start it again")


def check_node_start(model: Path, ros_module: str, ros: str) -> None:
    """Before a ROS node starts: ``model`` is an ONNX file of ``export-model`` with its
    sidecar (a ``TrainingError`` otherwise) and ``ros_module`` imports (a
    ``MissingRosError``, exit 13, otherwise); the examples print either as one line."""
    from paad_data.deploy.runtime import check_onnx_file, read_sidecar

    check_onnx_file(model, read_sidecar(model))
    try:
        importlib.import_module(ros_module)
    except ImportError:
        raise MissingRosError(ros_module, ros) from None


def start_node(argv: list[str] | None, *, name: str, description: str, ros_module: str,
               ros: str, encoding: str) -> tuple[OnboardDetector, list[str]]:
    """The example nodes' start: their arguments (the model, ``--threshold``,
    ``--consecutive``, ``--select``; the rest is left for ROS), then, before ROS starts,
    the model checked and loaded and ``ros_module`` imported. What fails is one line,
    ``NAME: error: ...``, and the error's exit code."""
    import argparse

    parser = argparse.ArgumentParser(prog=name, description=description)
    parser.add_argument("model", type=Path, help="paad.onnx of paad-data export-model")
    parser.add_argument("--threshold", type=float, default=0.5)
    parser.add_argument("--consecutive", type=int, default=3)
    parser.add_argument("--select", default="receive", choices=("receive", "stamp"))
    args, rest = parser.parse_known_args(argv)
    try:
        check_node_start(args.model, ros_module, ros)
        core = OnboardDetector(args.model, encoding=encoding, threshold=args.threshold,
                               consecutive=args.consecutive, select=args.select)
    except PaadError as err:
        sys.stderr.write(f"{name}: error: {err}\n")
        raise SystemExit(err.exit_code) from None
    return core, rest


class OnboardDetector:
    """The node's core: ``push`` every received message of the four topics, in receive
    order; it returns the steps that message made final.

    ``model`` is an ONNX file of ``export-model`` (run by onnxruntime) or any callable
    taking a batch of shard-like arrays. ``config`` defaults to the sidecar's extraction
    config (the topics, stamps, staleness limits, camera and path drawing the model was
    trained with). ``types`` maps each topic to its message type (default: the standard
    types under the config's topic names); ``encoding`` is ``ros1`` for a ROS 1 node's
    serialised messages, ``cdr`` for ROS 2's.
    """

    def __init__(self, model: Path | ModelFn, *, config: ExtractConfig | None = None,
                 encoding: str = ENC_ROS1, types: Mapping[str, str] | None = None,
                 rate_hz: float = 10.0, select: str = "receive", gamma: float = 0.95,
                 threshold: float = 0.5, consecutive: int = 3, start_ns: int | None = None,
                 msg_dirs: Sequence[Path] = (), threads: int | None = 1) -> None:
        horizon = names.HORIZON
        if isinstance(model, Path):
            from paad_data.deploy.runtime import OnnxModel

            onnx = OnnxModel(model, threads=threads)
            horizon = onnx.horizon
            config = config or onnx.sidecar.extraction_config()
            self.model: ModelFn = onnx
        else:
            self.model = model
        self.config = config = config or ExtractConfig()
        if config.camera.intrinsics == "camera-info":
            raise UsageError('camera.intrinsics = "camera-info": the node takes the camera '
                             "from the config; set camera.focal_px, cx_px and cy_px")
        t = config.topics
        topics = {"camera": t.camera.topic, "lidar": t.lidar.topic, "plan": t.plan.topic,
                  "mode": t.mode.topic}
        if types is None:
            types = {topic: DEFAULT_TYPES[role] for role, topic in topics.items()}
        self.source = LiveSource(types, encoding, msg_dirs)
        roles = resolve_topics(self.source.path, self.source.info, config)
        self.topics = {role: rt.topic for role, rt in roles.items()}
        self.reader = MessageReader(self.source.path, self.source, config, roles)
        self.maker = SampleMaker(config.camera)
        self.rate_hz = rate_hz
        self.settings = align_settings(config, rate_hz=rate_hz, select=select, keep_all=True,
                                       label=False)
        self.horizon = horizon
        self.weights = score_weights(horizon, gamma)
        self.alarms = AlarmRule(threshold, consecutive)
        self._start_ns = start_ns
        self._aligner: StreamingAligner | None = None
        self._seen_disengagements = 0
        self._disengagements: list[tuple[int, int]] = []  # (time, received), not yet reported

    @property
    def subscriptions(self) -> dict[str, str]:
        """topic -> message type (``pkg/msg/Name``) of each of the four inputs."""
        info = self.source.info.topics
        return {topic: info[topic].msgtype for topic in self.topics.values()}

    def push(self, topic: str, receive_ns: int, data: bytes | memoryview) -> list[StepResult]:
        """Take one serialised message received at ``receive_ns``; the steps now final."""
        raw = self.source.raw(topic, receive_ns, data)
        if self._aligner is None:
            start = receive_ns if self._start_ns is None else self._start_ns
            self._aligner = StreamingAligner(self.settings,
                                             ticks=StepClock(start, self.rate_hz))
        got = self.reader.read(raw)
        if got is None:
            return []
        mode = self.reader.mode
        while self._seen_disengagements < len(mode.disengagements):
            k = self._seen_disengagements
            self._disengagements.append((mode.disengagements[k],
                                         mode.disengagements_received[k]))
            self._seen_disengagements += 1
        return [self._step(s) for s in self._aligner.push(got[0], got[1], receive_ns, got[2])]

    def _step(self, sample: Sample) -> StepResult:
        mode_value = sample.inputs.get("mode")
        mode = "unknown" if mode_value is None else "autonomous" if mode_value else "manual"
        probs: npt.NDArray[np.float32] | None = None
        if sample.status is not None:
            status = _STATUS[sample.status]
        else:
            made, _ = self.maker.make(job_of(sample, self.config))
            if made is None:
                status = "bad_input"
            else:
                batch = {k: np.asarray(made[k])[None] for k in
                         (names.ARR_IMAGE, names.ARR_PATH_IMAGE, names.ARR_PATH_XY,
                          names.ARR_LIDAR)}
                batch[names.ARR_STAMP] = np.array([sample.tick_ns], np.int64)
                out = np.asarray(self.model(batch), dtype=np.float32)
                probs = out[0]
                status = "scored"
        score = float(probs.astype(np.float64) @ self.weights) if probs is not None else math.nan
        alarm = self.alarms.step(score, status == "scored" and mode == "autonomous")
        seen = tuple(d for d, received in self._disengagements if received <= sample.tick_ns)
        self._disengagements = [(d, r) for d, r in self._disengagements if r > sample.tick_ns]
        return StepResult(sample.tick_ns, status, mode, probs, score, alarm, seen)
