"""One recording to one shard: stream the messages, align, decode only the chosen frames,
render the path images and write the shard (under a temporary name)."""

from __future__ import annotations

import logging
from collections import Counter, deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.align import Sample, StreamingAligner
from paad_data.config import CameraConfig, ExtractConfig
from paad_data.extraction.helper import SampleProcess
from paad_data.health import Monitor
from paad_data.recording import open_recording
from paad_data.recording.base import Recording, RecordingInfo
from paad_data.sample.builder import (
    Job,
    MessageReader,
    SampleMaker,
    align_settings,
    job_of,
    resolve_camera,
)
from paad_data.sample.topics import RoleTopic, resolve_topics
from paad_data.store.writer import VLEN_BYTES, ArraySpec, ShardWriter

log = logging.getLogger(__name__)
PROGRESS_EVERY = 4096
FRAME_WARNINGS = 10  # frames warned about one by one per recording and kind; then a count


@dataclass
class Progress:
    """How far one recording's extraction is (messages read of the total, samples kept)."""

    recording: str
    messages: int = 0
    total_messages: int = 0
    samples: int = 0
    done: bool = False


ProgressFn = Callable[[Progress], None]


@dataclass
class Outcome:
    """What a pass over one recording found: samples kept, drops, skips, topics."""

    info: RecordingInfo
    topics: dict[str, RoleTopic]
    camera: CameraConfig
    n_ticks: int = 0
    n_samples: int = 0
    drops: Counter[str] = field(default_factory=Counter)
    skips: Counter[str] = field(default_factory=Counter)
    autonomous_s: float = 0.0
    disengagements: list[int] = field(default_factory=list)
    silent_roles: list[str] = field(default_factory=list)
    wrong_beams: dict[int, int] = field(default_factory=dict)  # skipped scans' range counts
    health: dict[str, Any] | None = None  # the recording-health report (paad_data.health)


def array_specs(config: ExtractConfig) -> list[ArraySpec]:
    cam = config.camera
    image = (ArraySpec(names.ARR_IMAGE, (), VLEN_BYTES) if config.output.image == "source"
             else ArraySpec(names.ARR_IMAGE, (cam.height_px, cam.width_px, 3), "uint8",
                            config.output.image_compressor))
    return [
        image,
        ArraySpec(names.ARR_PATH_IMAGE, (cam.height_px - cam.crop_top, cam.width_px), "uint8"),
        ArraySpec(names.ARR_PATH_XY, (cam.n_path_points, 2), "float32"),
        ArraySpec(names.ARR_LIDAR, (config.topics.lidar.n_beams,), "float32"),
        ArraySpec(names.ARR_LABEL, (config.sampling.horizon,), "uint8"),
        ArraySpec(names.ARR_STAMP, (), "int64"),
    ]


class RecordingPass:
    """One streaming pass; with a writer it extracts, without one it only counts (inspect).

    With ``helper_process`` the per-sample work (frame decoding, path drawing, chunk
    writing) runs in a ``SampleProcess`` beside this one, else in threads here; the
    shard's bytes are the same either way."""

    def __init__(
        self,
        path: Path,
        config: ExtractConfig,
        msg_dirs: Sequence[Path] = (),
        progress: ProgressFn | None = None,
        *,
        helper_process: bool = False,
    ) -> None:
        self.path = path
        self.config = config
        self.msg_dirs = tuple(msg_dirs)
        self.progress = progress
        self.helper_process = helper_process
        self.writer: ShardWriter | SampleProcess | None = None
        self._maker: SampleMaker | None = None
        self._decoder: ThreadPoolExecutor | None = None
        self._queued: deque[tuple[Job, Future[tuple[dict[str, Any] | None, list[int]]]]] = (
            deque()
        )
        self.monitor: Monitor | None = None

    def run(self, writer_path: Path | None) -> Outcome:
        try:
            if writer_path is not None and self.helper_process:
                # Started first: its imports overlap with opening the recording.
                try:
                    self.writer = SampleProcess(writer_path)
                except OSError as err:  # no process to be had: the threads do the work
                    log.info("%s: no sample process (%s); decoding on threads", self.path, err)
            with open_recording(self.path, self.msg_dirs) as rec:
                info = rec.info  # its warnings were logged by the recording as it found them
                topics = resolve_topics(self.path, info, self.config)
                camera = resolve_camera(self.path, rec, self.config)
                out = Outcome(info, topics, camera)
                output = self.config.output
                self._maker = SampleMaker(camera, output)
                if isinstance(self.writer, SampleProcess):
                    self.writer.start(array_specs(self.config), output.chunk_samples,
                                      output.compressor, camera, output)
                elif writer_path is not None:
                    self.writer = ShardWriter(writer_path, array_specs(self.config),
                                              output.chunk_samples, output.compressor)
                self._stream(rec, out)
        except BaseException:
            if self._decoder is not None:
                self._decoder.shutdown(cancel_futures=True)
            if self.writer is not None:
                self.writer.abort()
            raise
        return out

    def _stream(self, rec: Recording, out: Outcome) -> None:
        reader = MessageReader(self.path, rec, self.config, out.topics, out.skips)
        aligner = StreamingAligner(align_settings(self.config))
        if self.config.health.enabled:
            self.monitor = Monitor(self.config.health,
                                   {role: rt.topic for role, rt in out.topics.items()})
            reader.observe = self.monitor.observers()
            aligner.ages = {role: [] for role in ("camera", "lidar", "plan", "mode")}
            aligner.drop_runs = []
        status = Progress(self.path.name, total_messages=sum(
            out.info.topics[rt.topic].count for rt in out.topics.values()))
        count = 0
        # The loop runs for every message: names bound locally.
        read, push, emit, progress = reader.read, aligner.push, self._emit, self.progress
        for raw in rec.raw_messages(list(reader.role_of)):
            count += 1
            got = read(raw)
            if got is None:
                continue
            done = push(got[0], got[1], raw.log_time_ns, got[2])
            if done:
                for sample in done:
                    emit(sample, out)
            if progress is not None and count % PROGRESS_EVERY == 0:
                status.messages, status.samples = count, out.n_samples
                progress(status)
        lost = rec.damaged_skips(list(reader.role_of))
        if lost:  # messages of damaged chunks (each chunk warned about)
            out.skips["damaged_chunk"] += lost
        out.info = rec.info  # with the warnings found while reading
        out.autonomous_s = reader.mode.autonomous_s
        out.wrong_beams = dict(reader.wrong_beams)
        out.disengagements = list(reader.mode.disengagements)
        self._finish(aligner, out, status, count)
        if self.monitor is not None:
            out.health = self.monitor.report(
                mode_times=reader.mode.times, mode_auto=reader.mode.auto, ages=aligner.ages,
                max_age_ns=aligner.s.max_age_ns, drops=out.drops, n_ticks=out.n_ticks,
                drop_runs=aligner.drop_runs or [], end_ns=out.info.end_ns)

    def _finish(self, aligner: StreamingAligner, out: Outcome, status: Progress, count: int
                ) -> None:
        """End of the recording: the last samples, then the pass's counts."""
        for sample in aligner.finish():
            self._emit(sample, out)
        self._drain(out)
        out.n_ticks = aligner.n_ticks
        out.silent_roles = aligner.silent_roles()
        out.drops.update({k: v for k, v in aligner.drops.items() if v})
        if self.progress is not None:
            status.messages, status.samples, status.done = count, out.n_samples, True
            self.progress(status)

    def _emit(self, sample: Sample, out: Outcome) -> None:
        """Hand a sample on: to the helper process, or to a frame-decoding thread here
        (cv2 frees the GIL) while this one reads on; rows reach the writer in tick order."""
        if self.monitor is not None:
            kind = self.monitor.flagged_kind(sample.tick_ns)
            if kind is not None:  # in a span whose samples the config drops
                out.drops[f"health_{kind}"] += 1
                return
        if self.writer is None:  # inspect: no decoding
            out.n_samples += 1
            return
        job = job_of(sample, self.config, portable=isinstance(self.writer, SampleProcess))
        if isinstance(self.writer, SampleProcess):
            self.writer.submit(job)
            out.n_samples += 1  # corrected by the helper's Summary at the end
            return
        if self._decoder is None:
            self._decoder = ThreadPoolExecutor(1, thread_name_prefix="frame-decode")
        assert self._maker is not None
        self._queued.append((job, self._decoder.submit(self._maker.make, job)))
        while self._queued and (len(self._queued) > 8 or self._queued[0][1].done()):
            self._write_next(out)

    def _drain(self, out: Outcome) -> None:
        if isinstance(self.writer, SampleProcess):
            summary = self.writer.finish()
            out.n_samples -= summary.n_damaged
            self._found(out, summary.bad_frames, summary.n_damaged)
            self._kept_damaged(out, summary.damaged_frames)
        else:
            while self._queued:
                self._write_next(out)
            if self._decoder is not None:
                self._decoder.shutdown()
                self._decoder = None
            if self._maker is not None:
                self._kept_damaged(out, self._maker.damaged)
        for kind, what in (("undecodable_image", "do not decode (skipped)"),
                           ("damaged_image", "are damaged (kept as cv2 decodes them)")):
            if out.skips[kind] > FRAME_WARNINGS:
                log.warning("%s: %d more camera frames %s; %d in all, counted in the shard's "
                            "skips as %s", self.path, out.skips[kind] - FRAME_WARNINGS, what,
                            out.skips[kind], kind)

    def _kept_damaged(self, out: Outcome, frames: Sequence[tuple[int, str]]) -> None:
        """Count and report the damaged frames kept (stored as PNG of their pixels)."""
        for time_ns, warning in frames:
            out.skips["damaged_image"] += 1
            if out.skips["damaged_image"] <= FRAME_WARNINGS:
                log.warning("%s: camera frame at %d ns is damaged (libjpeg: %s); kept as cv2 "
                            "decodes it, stored as PNG", self.path, time_ns, warning)

    def _found(self, out: Outcome, bad_frames: Sequence[int], n_damaged: int) -> None:
        """Count and report frames that did not decode (the first ``FRAME_WARNINGS`` one by
        one, the rest in one line at the end) and samples left with none."""
        for time_ns in bad_frames:
            out.skips["undecodable_image"] += 1
            if out.skips["undecodable_image"] <= FRAME_WARNINGS:
                log.warning("%s: camera frame at %d ns does not decode; skipped", self.path,
                            time_ns)
        if n_damaged:
            out.drops["damaged_input"] += n_damaged

    def _write_next(self, out: Outcome) -> None:
        _, future = self._queued.popleft()
        row, bad = future.result()
        self._found(out, bad, int(row is None))
        if row is None:
            return
        assert isinstance(self.writer, ShardWriter)
        self.writer.append(row)
        out.n_samples += 1
