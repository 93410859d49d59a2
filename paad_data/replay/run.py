"""``paad-data replay``: stream recordings through a trained model (and the LiDAR baseline),
score the alarms against the drive mode, and write scores.csv, timelines and report.json."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.errors import DatasetError, UsageError
from paad_data.recording import find_recordings
from paad_data.replay.figure import save_timeline
from paad_data.replay.report import (
    RecordingResult,
    ReplaySettings,
    report_dict,
    score_trace,
    write_report,
    write_scores,
)
from paad_data.replay.stream import (
    Pacer,
    Predictor,
    ProgressFn,
    StreamSettings,
    Timing,
    stream_recording,
)
from paad_data.viz.plot import check_format

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReplayResult:
    out_dir: Path
    results: list[RecordingResult]
    report: dict[str, Any]
    scores_csv: Path
    report_json: Path
    timelines: list[Path]
    timing: Timing
    mcaps: list[Path] = field(default_factory=list)  # with --mcap: one per recording


def model_predictor(checkpoint: Path, device: str = "cpu") -> tuple[Predictor, int, Any]:
    """``(predictor, horizon, train config)`` for a checkpoint: the predictor is
    ``paad_data.model.checkpoint.predict``, the evaluator's normalisation and batching."""
    from paad_data.model.checkpoint import load_checkpoint, predict
    from paad_data.model.device import place

    model, config = load_checkpoint(checkpoint, place(device, None).device)

    def run(batch: Any) -> Any:
        return predict(model, batch)

    return run, int(config.model.horizon), config


def onnx_predictor(model: Path, threads: int | None = 1
                   ) -> tuple[Predictor, int, ExtractConfig | None]:
    """``(predictor, horizon, extraction config)`` for a model written by
    ``export-model``: onnxruntime runs it (no torch); the config is its sidecar's."""
    from paad_data.deploy.runtime import OnnxModel

    onnx = OnnxModel(model, threads=threads)
    return onnx, onnx.horizon, onnx.sidecar.extraction_config()


def dataset_config(dataset: Path) -> ExtractConfig | None:
    """The extraction config stored in the dataset's shards (None if there is none):
    replay must render inputs as they were rendered for training."""
    from paad_data.store.layout import open_shard, shards_dir

    shards = sorted(shards_dir(dataset).glob(f"*{names.SHARD_SUFFIX}"))
    for shard in shards:
        try:
            stored = open_shard(dataset, shard.name[: -len(names.SHARD_SUFFIX)]).attrs.asdict()
        except (DatasetError, OSError, ValueError):
            continue
        data = stored.get(names.ATTR_CONFIG)
        if isinstance(data, dict):
            return ExtractConfig.from_dict(data, source=f"{shard} (stored config)")
    return None


def replay(
    recordings: Sequence[Path], out_dir: Path, settings: ReplaySettings, *,
    checkpoint: Path | None = None, predictor: Predictor | None = None,
    horizon: int = names.HORIZON, config: ExtractConfig | None = None,
    msg_dirs: Sequence[Path] = (), device: str = "cpu", threads: int | None = 1,
    pacer: Pacer | None = None, progress: ProgressFn | None = None,
    figure_format: str = "png", model: Path | None = None, mcap: Path | None = None,
) -> ReplayResult:
    """Replay ``recordings`` through the model of ``checkpoint`` (or ``predictor``, whose
    outputs have ``horizon`` steps) and write the outputs into ``out_dir``.

    ``config`` (how inputs are rendered) defaults to the one stored in the dataset the
    checkpoint was trained on, else to the extraction defaults. ``threads`` sets torch's
    CPU threads while the checkpoint's model runs (None: leave them): one is fastest for
    the tiny model's small batches, several times so on a machine with other work.

    ``model`` (instead of ``checkpoint``) is an ONNX file of ``export-model``, run by
    onnxruntime with ``threads`` threads; its sidecar's extraction config is the default
    ``config``. ``mcap``: also write an annotated MCAP per recording (``replay.mcap_out``):
    that file for one recording, else ``mcap/<recording name>.mcap``.
    """
    settings.check()
    figure_format = check_format(figure_format).value
    paths = find_recordings(list(recordings))
    if not paths:
        raise UsageError(f"{', '.join(map(str, recordings))}: no recording found")
    if predictor is None:
        predictor, horizon, config = _load_model(checkpoint, model, config, device, threads)
    config = config or ExtractConfig()
    stream = StreamSettings(rate_hz=settings.rate_hz, horizon=horizon,
                            batch_size=settings.batch_size, realtime=settings.realtime,
                            baseline=settings.lidar if settings.baseline else None,
                            select=settings.select)
    frames = None
    if mcap is not None:
        from paad_data.replay.mcap_out import OverlayRecorder, mcap_path, write_annotated_mcap

        _check_mcap_target(mcap, len(paths))
        predictor = frames = OverlayRecorder(predictor, settings.gamma, horizon)
    _prepare(out_dir)
    results, total = [], Timing()
    mcaps: list[Path] = []
    with _torch_threads(threads if checkpoint is not None else None):
        for path in paths:
            trace = stream_recording(path, config, predictor, stream, msg_dirs=tuple(msg_dirs),
                                     pacer=pacer, progress=progress)
            total.add(trace.timing)
            results.append(score_trace(trace, settings))
            if frames is not None and mcap is not None:
                with _quiet_recording_warnings():  # logged (and kept) on the first reading
                    mcaps.append(write_annotated_mcap(
                        mcap_path(mcap, path, len(paths)), results[-1], settings,
                        config=config, msg_dirs=tuple(msg_dirs), frames=frames))
                frames.reset()
            log.info("%s: %d steps, %d scored, %d disengagements", path, len(trace.tick_ns),
                     int(trace.scored.sum()), len(trace.disengagements_ns))
    scores_csv = write_scores(out_dir / names.REPLAY_SCORES_FILE, results)
    timeline_dir = out_dir / names.REPLAY_TIMELINE_DIR
    timeline_dir.mkdir(exist_ok=True)
    timelines = [save_timeline(timeline_dir / f"{r.trace.name}.{figure_format}", r, settings)
                 for r in results]
    if frames is not None:
        frames.close()
    report = report_dict(results, settings, checkpoint, total)
    report["model"] = None if model is None else str(model)
    report["outputs"] = {"scores": scores_csv.name,
                         "timelines": [str(p.relative_to(out_dir)) for p in timelines],
                         "mcap": [str(p) for p in mcaps]}
    report_json = write_report(out_dir / names.REPLAY_REPORT_FILE, report)
    return ReplayResult(out_dir, results, report, scores_csv, report_json, timelines, total,
                        mcaps)


def _load_model(checkpoint: Path | None, model: Path | None, config: ExtractConfig | None,
                device: str, threads: int | None
                ) -> tuple[Predictor, int, ExtractConfig | None]:
    """The predictor of ``checkpoint`` (torch) or ``model`` (onnxruntime), its horizon, and
    ``config`` or else the extraction config the model was trained on."""
    if checkpoint is not None and model is not None:
        raise UsageError("--checkpoint and --model: give one model, not both")
    if model is not None:
        predictor, horizon, stored = onnx_predictor(model, threads)
        if config is None and stored is None:
            log.warning("%s: its sidecar holds no extraction config; rendering with the "
                        "extraction defaults (give --config to choose)", model)
        return predictor, horizon, config or stored
    if checkpoint is None:
        raise UsageError("no model: give --checkpoint RUN_DIR/best.pt or --model paad.onnx")
    predictor, horizon, train_config = model_predictor(checkpoint, device)
    if config is None:
        config = dataset_config(Path(train_config.dataset))
        if config is None:
            log.warning("%s: the training dataset %s holds no stored config; rendering "
                        "with the extraction defaults (give --config to choose)",
                        checkpoint, train_config.dataset)
    return predictor, horizon, config


def _check_mcap_target(mcap: Path, n_recordings: int) -> None:
    """``--mcap`` names a file for one recording, a folder (made if missing) for several."""
    if n_recordings == 1:
        if mcap.is_dir():
            raise UsageError(f"--mcap {mcap}: is a folder; give the .mcap file to write")
        return
    if mcap.exists() and not mcap.is_dir():
        raise UsageError(f"--mcap {mcap}: {n_recordings} recordings write one MCAP each; "
                         "give a folder")
    mcap.mkdir(parents=True, exist_ok=True)


@contextmanager
def _quiet_recording_warnings() -> Iterator[None]:
    """The recording readers' warnings dropped inside: a recording read a second time (for
    ``--mcap``) warns again of what its first reading logged and ``report.json`` holds."""
    logger = logging.getLogger("paad_data.recording")
    before = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(before)


@contextmanager
def _torch_threads(threads: int | None) -> Iterator[None]:
    """torch's intra-op CPU threads set to ``threads`` inside, restored after."""
    if threads is None:
        yield
        return
    if threads < 1:
        raise UsageError(f"--threads {threads}: give at least 1")
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _prepare(out_dir: Path) -> None:
    """Create the output folder; an old report goes first, so that a replay that stops
    half-way never leaves a report beside scores it did not count."""
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"{out_dir}: exists and is not a folder; choose another -o")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / names.REPLAY_REPORT_FILE).unlink(missing_ok=True)
