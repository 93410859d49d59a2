"""What extraction would make at one moment of a recording (``paad-data preview REC --at S``).

It runs the extraction's own streaming pass (``paad_data.extraction.pipeline.RecordingPass``:
the stamps, the causal aligner, the labels, the decoders and the path renderer) on the
recording up to that moment, with the shard writer replaced by one that keeps the samples
either side of it and then stops the pass. Nothing here re-implements a step of extraction.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.errors import UsageError
from paad_data.extraction.pipeline import RecordingPass
from paad_data.recording import open_recording
from paad_data.store.frames import frame_of
from paad_data.store.writer import ShardWriter
from paad_data.viz import preview

_NS = 1_000_000_000


class _Reached(Exception):  # noqa: N818 - a signal, not an error
    """The first sample after the requested moment has been seen: stop the pass."""


class _Keeper(ShardWriter):
    """In place of the shard writer: keeps the last sample at or before ``at_ns`` and the
    first one after it, then stops the pass. Writes nothing."""

    def __init__(self, at_ns: int) -> None:  # no folder, no writer thread
        self.at_ns = at_ns
        self.n = 0
        self.before: dict[str, npt.NDArray[Any]] | None = None
        self.after: dict[str, npt.NDArray[Any]] | None = None

    def append(self, row: Mapping[str, npt.ArrayLike]) -> None:
        kept = {k: np.array(v, copy=True) for k, v in row.items()}
        self.n += 1
        if int(kept[names.ARR_STAMP]) <= self.at_ns:
            self.before = kept
            return
        self.after = kept
        raise _Reached

    def close(self, attrs: Mapping[str, Any]) -> int:
        del attrs
        return self.n

    def abort(self) -> None:
        return None


@dataclass(frozen=True)
class FrameSample:
    """The sample extraction makes nearest to ``at_ns`` (its ``names.ARR_*`` arrays)."""

    recording: Path
    start_ns: int  # the recording's first message
    at_ns: int
    tick_ns: int
    arrays: dict[str, npt.NDArray[Any]]
    config: ExtractConfig


def sample_at(
    recording: Path,
    at_s: float,
    config: ExtractConfig | None = None,
    msg_dirs: Sequence[Path] = (),
) -> FrameSample:
    """The sample extraction would write nearest to ``at_s`` seconds after the recording's
    first message; UsageError when none lies within one tick of it (manual mode, a stale
    stream, or the censored end)."""
    config = config or ExtractConfig()
    recording = Path(recording)
    with open_recording(recording, msg_dirs) as rec:
        start_ns, end_ns = rec.info.start_ns, rec.info.end_ns
    duration_s = (end_ns - start_ns) / _NS
    if not 0 <= at_s <= duration_s:
        raise UsageError(f"--at {at_s:g}: {recording} lasts {duration_s:.1f} s; give a time "
                         "in seconds from its start")
    at_ns = start_ns + round(at_s * _NS)
    keeper = _Keeper(at_ns)
    runner = RecordingPass(recording, config, msg_dirs)
    runner.writer = keeper
    with contextlib.suppress(_Reached):
        runner.run(None)
    found = [s for s in (keeper.before, keeper.after) if s is not None]
    if not found:
        raise UsageError(f"{recording}: extraction makes no datapoint from it; see "
                         f"`paad-data inspect {recording}`")
    best = min(found, key=lambda s: abs(int(s[names.ARR_STAMP]) - at_ns))
    tick_ns = int(best[names.ARR_STAMP])
    tolerance_ns = round(_NS / config.sampling.rate_hz)
    if abs(tick_ns - at_ns) > tolerance_ns:
        near = ", ".join(f"{seconds_after(int(s[names.ARR_STAMP]), start_ns):.2f} s"
                         for s in found)
        raise UsageError(
            f"{recording}: no datapoint within {tolerance_ns / _NS:.2f} s of {at_s:g} s "
            f"(nearest: {near}): the robot was in manual mode, a stream was stale, or the "
            "end is censored there"
        )
    return FrameSample(recording, start_ns, at_ns, tick_ns, best, config)


def seconds_after(ns: int, start_ns: int) -> float:
    """Seconds from ``start_ns`` to ``ns`` to the 10 ms shown, never -0.00 (a tick a hair
    before the recording's first message)."""
    return round((ns - start_ns) / _NS, 2) + 0.0


def frame_picture(frame: FrameSample) -> preview.U8:
    """The sample's tile (camera + path, LiDAR) above the path image extraction rendered."""
    import cv2

    a = frame.arrays
    camera = frame.config.camera
    t_s = seconds_after(frame.tick_ns, frame.start_ns)
    label = a[names.ARR_LABEL]
    first = int(label.argmax()) if label.any() else -1
    caption = f"{frame.recording.name} t={t_s:.2f}s"
    caption += f" fail@{first}" if first >= 0 else " normal"
    point = preview.Datapoint(frame_of(a[names.ARR_IMAGE]), a[names.ARR_PATH_XY],
                              a[names.ARR_LIDAR], label, caption)
    tile = preview.datapoint_tile(point, camera)
    path_image = a[names.ARR_PATH_IMAGE]
    bottom = np.full((path_image.shape[0], tile.shape[1], 3), preview.BACKGROUND, np.uint8)
    bottom[:, : path_image.shape[1]] = np.repeat(path_image[:, :, None], 3, axis=2)
    x0 = path_image.shape[1] + 8
    lines = [
        "path image (as extracted)",
        f"asked {seconds_after(frame.at_ns, frame.start_ns):.2f} s, tick {t_s:.2f} s",
        "label " + "".join(str(int(v)) for v in label),
        f"first failure step {first}" if first >= 0 else "no failure in the horizon",
        f"plan points {int(np.isfinite(a[names.ARR_PATH_XY]).all(axis=1).sum())}",
    ]
    for k, text in enumerate(lines):
        cv2.putText(bottom, text, (x0, 18 + 20 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    preview.INK, 1, cv2.LINE_AA)
    return np.ascontiguousarray(np.concatenate([tile, bottom], axis=0))


def preview_frame(
    recording: Path,
    at_s: float,
    out: Path,
    *,
    config: ExtractConfig | None = None,
    msg_dirs: Sequence[Path] = (),
    scale: float = 1.0,
) -> FrameSample:
    """Write the picture of ``sample_at(recording, at_s)`` to ``out``; returns the sample."""
    frame = sample_at(recording, at_s, config, msg_dirs)
    preview.write_png(out, preview.scaled(frame_picture(frame), scale))
    return frame
