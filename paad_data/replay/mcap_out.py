"""``replay --mcap``: one recording and what the detector made of it, as an MCAP file that
Foxglove opens with no set-up.

It holds the recording's four input streams at their original receive times, copied byte
for byte with their ROS definitions (``ros1msg`` schemas and ``ros1`` messages for ROS1
sources, ``ros2msg`` and ``cdr`` for ROS2 ones, so Foxglove decodes them natively), and
JSON channels whose JSON schemas are written here, under Foxglove's well-known schema
names where one fits:

- ``/paad/score`` (``paad.Score``), per step: status, drive mode, score, threshold,
  alarm (with ``--baseline lidar`` also the baseline's score, alarm, blocked fraction);
- ``/paad/probabilities`` (``paad.Probabilities``), per scored step: the T probabilities;
- ``/paad/alarm`` (``paad.Alarm``), per alarm: detector, score, false detection or not;
- ``/paad/disengagement`` (``paad.Disengagement``), per disengagement at its time:
  detected or not, and the lead time, per detector;
- ``/paad/events`` (``foxglove.Log``): each alarm and disengagement as a line of
  Foxglove's Log panel;
- ``/paad/camera_path`` (``foxglove.CompressedImage``), per scored step: the model's
  camera image with its path image drawn in, green to red by the step's score;
- ``/paad/scan`` (``foxglove.LaserScan``), per LiDAR message at its receive time.

Bytes fields are base64 in JSON, as Foxglove reads them. Messages are written in time
order, zstd-compressed, with the summary and chunk indexes.
"""

from __future__ import annotations

import base64
import heapq
import json
import math
import tempfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

import paad_data
from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.recording import header_stamp_ns, open_recording
from paad_data.replay.alarms import score_weights
from paad_data.replay.report import LIDAR, MODEL, RecordingResult, ReplaySettings
from paad_data.replay.stream import MODE_NAMES, STATUSES, Predictor
from paad_data.sample.topics import resolve_topics

_NS = 1_000_000_000
TOPIC_SCORE = "/paad/score"
TOPIC_PROBABILITIES = "/paad/probabilities"
TOPIC_ALARM = "/paad/alarm"
TOPIC_DISENGAGEMENT = "/paad/disengagement"
TOPIC_EVENTS = "/paad/events"
TOPIC_CAMERA = "/paad/camera_path"
TOPIC_SCAN = "/paad/scan"
CAMERA_FRAME = "camera"
LIDAR_FRAME = "laser"

_TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0},
    "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
_VECTOR3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUATERNION = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_NUMBER_OR_NULL = {"type": ["number", "null"]}


def _schema(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "description": description, "type": "object", "properties": properties}


# Foxglove's well-known schemas, written from their published field lists.
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.CompressedImage": _schema(
        "foxglove.CompressedImage", "A compressed image", {
            "timestamp": _TIME, "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"}}),
    "foxglove.LaserScan": _schema(
        "foxglove.LaserScan", "A single scan from a planar laser range-finder", {
            "timestamp": _TIME, "frame_id": {"type": "string"},
            "pose": {"type": "object", "properties": {"position": _VECTOR3,
                                                      "orientation": _QUATERNION}},
            "start_angle": {"type": "number"}, "end_angle": {"type": "number"},
            "ranges": {"type": "array", "items": {"type": "number"}},
            "intensities": {"type": "array", "items": {"type": "number"}}}),
    "foxglove.Log": _schema(
        "foxglove.Log", "A log message", {
            "timestamp": _TIME,
            "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5],
                      "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
            "message": {"type": "string"}, "name": {"type": "string"},
            "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}}),
    "paad.Score": _schema(
        "paad.Score", "One replay step: its status and the detectors' scores and alarms", {
            "timestamp": _TIME, "recording": {"type": "string"},
            "status": {"type": "string", "enum": list(STATUSES)},
            "mode": {"type": "string", "enum": list(MODE_NAMES.values())},
            "score": _NUMBER_OR_NULL, "threshold": {"type": "number"},
            "alarm": {"type": "boolean"}, "lidar_score": _NUMBER_OR_NULL,
            "lidar_alarm": {"type": "boolean"}, "lidar_blocked": _NUMBER_OR_NULL}),
    "paad.Probabilities": _schema(
        "paad.Probabilities", "The model's failure probabilities along the horizon", {
            "timestamp": _TIME,
            "probabilities": {"type": "array", "items": {"type": "number"}}}),
    "paad.Alarm": _schema(
        "paad.Alarm", "An alarm raised by a detector", {
            "timestamp": _TIME, "detector": {"type": "string"}, "score": {"type": "number"},
            "false_detection": {"type": "boolean"}}),
    "paad.Disengagement": _schema(
        "paad.Disengagement", "A disengagement (autonomous to manual) and who foresaw it", {
            "timestamp": _TIME,
            "detected": {"type": "object", "additionalProperties": {"type": "boolean"}},
            "lead_time_s": {"type": "object",
                            "additionalProperties": {"type": ["number", "null"]}}}),
}
CHANNELS = {TOPIC_SCORE: "paad.Score", TOPIC_PROBABILITIES: "paad.Probabilities",
            TOPIC_ALARM: "paad.Alarm", TOPIC_DISENGAGEMENT: "paad.Disengagement",
            TOPIC_EVENTS: "foxglove.Log", TOPIC_CAMERA: "foxglove.CompressedImage",
            TOPIC_SCAN: "foxglove.LaserScan"}
_LOG_WARNING, _LOG_ERROR = 3, 4


def mcap_path(target: Path, recording: Path, n_recordings: int) -> Path:
    """The file for ``recording``: ``target`` itself for a replay of one recording, else
    ``target/<recording name>.mcap``."""
    return target if n_recordings == 1 else target / f"{recording.name}.mcap"


def _time(ns: int) -> dict[str, int]:
    return {"sec": int(ns) // _NS, "nsec": int(ns) % _NS}


def _num(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


def _json(data: Mapping[str, Any]) -> bytes:
    return json.dumps(data, separators=(",", ":"), allow_nan=False).encode()


def overlay(image: npt.NDArray[np.uint8], path_image: npt.NDArray[np.uint8], score: float
            ) -> npt.NDArray[np.uint8]:
    """The camera image with the path image laid over its bottom rows (where the crop
    took it from), in a colour from green (score 0) to red (score 1), half transparent."""
    out = np.array(image, dtype=np.float32, copy=True)
    top = out.shape[0] - path_image.shape[0]
    s = min(max(score, 0.0), 1.0) if math.isfinite(score) else 0.0
    colour = np.array([255.0 * s, 255.0 * (1.0 - s), 0.0], dtype=np.float32)
    alpha = (path_image.astype(np.float32) / 255.0)[..., None] * 0.6
    rows = out[top:]
    out[top:] = rows * (1.0 - alpha) + colour * alpha
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


class OverlayRecorder:
    """A predictor that calls ``predictor`` and keeps, per scored step, the JPEG of its
    camera image with the path drawn in (in a temporary file, not in memory)."""

    def __init__(self, predictor: Predictor, gamma: float, horizon: int) -> None:
        self.predictor = predictor
        self._weights = score_weights(horizon, gamma)
        self._file: IO[bytes] = tempfile.TemporaryFile()  # noqa: SIM115 - closed by close()
        self._index: dict[int, tuple[int, int]] = {}

    def __call__(self, batch: Mapping[str, npt.NDArray[Any]]) -> npt.ArrayLike:
        import cv2

        out = np.asarray(self.predictor(batch), dtype=np.float32)
        scores = out.astype(np.float64) @ self._weights if out.ndim == 2 else np.full(
            len(out), np.nan)
        images, paths = batch[names.ARR_IMAGE], batch[names.ARR_PATH_IMAGE]
        for i, stamp in enumerate(np.asarray(batch[names.ARR_STAMP]).tolist()):
            drawn = overlay(images[i], paths[i], float(scores[i]) if i < len(scores) else 0.0)
            ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(drawn, cv2.COLOR_RGB2BGR),
                                    [cv2.IMWRITE_JPEG_QUALITY, 90])
            if ok:
                data = jpeg.tobytes()
                self._file.seek(0, 2)
                self._index[int(stamp)] = (self._file.tell(), len(data))
                self._file.write(data)
        return out

    def jpeg(self, stamp_ns: int) -> bytes | None:
        where = self._index.get(stamp_ns)
        if where is None:
            return None
        self._file.seek(where[0])
        return self._file.read(where[1])

    def reset(self) -> None:
        """Forget the frames kept (the next recording starts)."""
        self._file.seek(0)
        self._file.truncate()
        self._index.clear()

    def close(self) -> None:
        self._file.close()


@dataclass(frozen=True)
class _Event:
    """One message to write: its time, a tie-breaker, its channel and its bytes (or how
    to make them when it is written)."""

    time_ns: int
    order: int
    topic: str
    data: bytes | Callable[[], bytes | None]


def _step_events(result: RecordingResult, settings: ReplaySettings,
                 frames: OverlayRecorder | None) -> list[_Event]:
    """The detector's messages of one recording, in time order."""
    t = result.trace
    model = result.detections[MODEL]
    lidar = result.detections.get(LIDAR)
    events: list[_Event] = []
    for i, tick in enumerate(t.tick_ns.tolist()):
        status = STATUSES[int(t.status[i])]
        score: dict[str, Any] = {
            "timestamp": _time(tick), "recording": t.name, "status": status,
            "mode": MODE_NAMES[int(t.mode[i])], "score": _num(float(model.scores[i])),
            "threshold": settings.threshold, "alarm": bool(model.alarms[i])}
        if lidar is not None:
            score |= {"lidar_score": _num(float(lidar.scores[i])),
                      "lidar_alarm": bool(lidar.alarms[i]),
                      "lidar_blocked": _num(float(t.blocked[i]))}
        events.append(_Event(tick, 0, TOPIC_SCORE, _json(score)))
        if t.status[i] == STATUSES.index("scored"):
            probs = [float(p) for p in t.probabilities[i]]
            events.append(_Event(tick, 1, TOPIC_PROBABILITIES, _json(
                {"timestamp": _time(tick), "probabilities": probs})))
            if frames is not None:
                events.append(_Event(tick, 2, TOPIC_CAMERA, _camera_maker(frames, tick)))
    for name, det in result.detections.items():
        m = det.matching
        for k, alarm in enumerate(m.alarms_ns.tolist()):
            i = int(np.searchsorted(t.tick_ns, alarm))
            false = bool(m.false_alarm[k])
            events.append(_Event(alarm, 3, TOPIC_ALARM, _json(
                {"timestamp": _time(alarm), "detector": name, "score": float(det.scores[i]),
                 "false_detection": false})))
            text = f"{name} alarm: score {float(det.scores[i]):.3f}" + (
                " (false detection)" if false else "")
            events.append(_Event(alarm, 4, TOPIC_EVENTS, _log(alarm, _LOG_WARNING, text)))
    for k, dis in enumerate(t.disengagements_ns.tolist()):
        detected = {n: bool(d.matching.detected[k]) for n, d in result.detections.items()}
        lead = {n: (round(int(d.matching.lead_ns[k]) / _NS, 3) if detected[n] else None)
                for n, d in result.detections.items()}
        events.append(_Event(dis, 5, TOPIC_DISENGAGEMENT, _json(
            {"timestamp": _time(dis), "detected": detected, "lead_time_s": lead})))
        said = ", ".join(f"{n} {'detected' if v else 'missed'}" for n, v in detected.items())
        events.append(_Event(dis, 6, TOPIC_EVENTS,
                             _log(dis, _LOG_ERROR, f"disengagement ({said})")))
    events.sort(key=lambda e: (e.time_ns, e.order))
    return events


def _log(time_ns: int, level: int, message: str) -> bytes:
    return _json({"timestamp": _time(time_ns), "level": level, "message": message,
                  "name": "paad-data replay", "file": "", "line": 0})


def _camera_maker(frames: OverlayRecorder, tick: int) -> Callable[[], bytes | None]:
    def make() -> bytes | None:
        jpeg = frames.jpeg(tick)
        if jpeg is None:
            return None
        return _json({"timestamp": _time(tick), "frame_id": CAMERA_FRAME,
                      "data": base64.b64encode(jpeg).decode("ascii"), "format": "jpeg"})
    return make


def _scan_json(msg: Any, time_ns: int) -> bytes:
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    intensities = np.asarray(getattr(msg, "intensities", ()), dtype=np.float64)
    # JSON has no inf or NaN: a beam without a return is written as range_max's next float.
    no_return = float(np.nextafter(np.float32(msg.range_max), np.float32(np.inf)))
    ranges = np.where(np.isfinite(ranges), np.round(ranges, 4), no_return)
    intensities = np.where(np.isfinite(intensities), intensities, 0.0)
    return _json({
        "timestamp": _time(time_ns), "frame_id": LIDAR_FRAME,
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "start_angle": float(msg.angle_min), "end_angle": float(msg.angle_max),
        "ranges": ranges.tolist(), "intensities": intensities.tolist()})


_SCHEMA_ENCODINGS = {"ros1": "ros1msg", "cdr": "ros2msg"}


def _ros1_name(msgtype: str) -> str:
    pkg, _, name = msgtype.split("/")
    return f"{pkg}/{name}"


def write_annotated_mcap(out: Path, result: RecordingResult, settings: ReplaySettings, *,
                         config: ExtractConfig, msg_dirs: tuple[Path, ...] = (),
                         frames: OverlayRecorder | None = None) -> Path:
    """Write ``out`` for the replayed recording of ``result`` (see the module's table)."""
    from mcap.writer import CompressionType, Writer

    path = result.trace.path
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"{names.TMP_PREFIX}{out.name}")
    with open_recording(path, msg_dirs) as rec, tmp.open("wb") as f:
        topics = resolve_topics(path, rec.info, config)
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"paad-data {paad_data.__version__}")
        channel: dict[str, int] = {}
        seq: dict[str, int] = {}
        lidar_topic = topics["lidar"].topic
        for role in ("camera", "lidar", "plan", "mode"):
            topic = topics[role].topic
            msgtype, encoding, text = rec.definition(topic)
            name = _ros1_name(msgtype) if encoding == "ros1" else msgtype
            schema = writer.register_schema(name, _SCHEMA_ENCODINGS[encoding], text.encode())
            channel[topic] = writer.register_channel(topic, encoding, schema,
                                                     metadata={"paad.role": role})
        ids: dict[str, int] = {}
        for topic, schema_name in CHANNELS.items():
            if schema_name not in ids:
                ids[schema_name] = writer.register_schema(
                    schema_name, "jsonschema", json.dumps(SCHEMAS[schema_name]).encode())
            channel[topic] = writer.register_channel(topic, "json", ids[schema_name])

        def add(topic: str, time_ns: int, data: bytes) -> None:
            n = seq.get(topic, 0)
            seq[topic] = n + 1
            writer.add_message(channel[topic], log_time=time_ns, data=data,
                               publish_time=time_ns, sequence=n)

        def inputs() -> Iterator[tuple[int, int, str, Any]]:
            for k, raw in enumerate(rec.raw_messages(list(channel)[:4])):
                yield raw.log_time_ns, -1, raw.topic, (k, raw)

        events = ((e.time_ns, e.order, e.topic, e) for e in
                  _step_events(result, settings, frames))
        for time_ns, _, topic, item in heapq.merge(inputs(), events,
                                                   key=lambda x: (x[0], x[1])):
            if isinstance(item, _Event):
                data = item.data() if callable(item.data) else item.data
                if data is not None:
                    add(topic, time_ns, data)
                continue
            raw = item[1]
            add(topic, time_ns, bytes(raw.data))
            if topic == lidar_topic:
                msg = rec.decode(raw)
                if msg is not None:
                    stamp = header_stamp_ns(msg) or time_ns
                    add(TOPIC_SCAN, time_ns, _scan_json(msg, stamp))
        writer.finish()  # type: ignore[no-untyped-call]
    tmp.replace(out)
    return out
