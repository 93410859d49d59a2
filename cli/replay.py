"""``paad-data replay``: stream recordings through a trained model at 10 Hz, as the robot
would, and count the disengagements its alarms would have caught (REFERENCE.md,
"Real-time test")."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import typer
from paad_data.cli._common import bars, console
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from paad_data.viz.plot import FigureFormat


def replay(
    recordings: list[str] = typer.Argument(
        ..., metavar="RECORDINGS",
        help="Recordings (ROS1 .bag, ROS2 bag folders, .mcap) or folders holding them; "
        "paths or URLs."
    ),
    checkpoint: str | None = typer.Option(
        None, "--checkpoint", help="RUN_DIR/best.pt of a train run (or give --model)."
    ),
    model: Path | None = typer.Option(
        None, "--model", help="An ONNX model of export-model, run by onnxruntime (no torch)."
    ),
    mcap: str | None = typer.Option(
        None, "--mcap", help="Also write an annotated MCAP for Foxglove (several recordings: "
        "a folder of RECORDING.mcap); a path or a URL (uploaded)."
    ),
    rate_hz: float = typer.Option(10.0, "--rate-hz", help="Steps per second of the detector."),
    gamma: float = typer.Option(0.95, "--gamma", help="Discount of the score over the horizon."),
    threshold: float = typer.Option(0.5, "--threshold", help="Score above which a step counts."),
    consecutive: int = typer.Option(
        3, "--consecutive", help="Scores in a row above the threshold that raise an alarm."
    ),
    window_s: float = typer.Option(
        5.0, "--window-s", help="An alarm detects a disengagement at most this long after it."
    ),
    realtime: bool = typer.Option(
        False, "--realtime", help="Pace the replay to the recording's clock (default: fast)."
    ),
    baseline: Literal["lidar"] | None = typer.Option(
        None, "--baseline", help="Also score a baseline beside the model: lidar."
    ),
    select: Literal["stamp", "receive"] | None = typer.Option(
        None, "--select",
        help="Which message a step takes: stamp or receive (default: the training dataset's "
        "sampling.select).",
    ),
    config_file: Path | None = typer.Option(
        None, "--dataset-config", "--config",
        help="Extraction config (TOML) to render inputs with (default: the training dataset's).",
    ),
    msg_dir: list[Path] = typer.Option(
        [], "--msg-dir", metavar="DIR",
        help="Folder of .msg definitions for custom types (repeatable)."
    ),
    device: Literal["auto", "cpu", "cuda"] = typer.Option(
        "cpu", "--device", help="Where the model runs."
    ),
    threads: int = typer.Option(
        1, "--threads", help="torch CPU threads for the model (1 is fastest for the tiny one)."
    ),
    output: str = typer.Option(
        "replay", "--output", "-o", help="Folder or URL for scores.csv, report.json, timelines/."
    ),
    figure_format: FigureFormat = typer.Option(
        FigureFormat.PNG, "--figure-format",
        help="File format of the figures: png, pdf or svg (vector).",
    ),
) -> None:
    """Replay RECORDINGS through the model of --checkpoint (or --model); report detections
    per recording."""
    from paad_data.cli._storage import local_only, session

    from paad_data.config import load_config
    from paad_data.paths import check_output, require_checkpoint
    from paad_data.recording.remote import found_recordings
    from paad_data.replay.report import ReplaySettings
    from paad_data.replay.run import replay as run_replay

    settings = ReplaySettings(rate_hz=rate_hz, gamma=gamma, threshold=threshold,
                              consecutive=consecutive, window_s=window_s, realtime=realtime,
                              baseline=baseline, select=select)
    settings.check()
    config = load_config(config_file) if config_file is not None else None
    where = session()
    found = found_recordings(recordings)
    check_output(output, "-o")  # before any recording is staged or read
    check_output(mcap, "--mcap", file=len(found) == 1)
    local = [where.recording(r) for r in found]
    out_dir = where.output(output)
    weights = where.input(checkpoint) if checkpoint is not None else None
    if weights is not None:
        require_checkpoint(weights, shown=where.shown(checkpoint), option="--checkpoint")
    if config is None and weights is not None:
        config = _trained_config(where, weights)
    annotated = None if mcap is None else (
        where.output_file(mcap) if len(local) == 1 else where.output(mcap))
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("steps"), TimeElapsedColumn())
    with bars(*columns) as bar:
        tasks: dict[str, Any] = {}

        def progress(name: str, done: int, total: int) -> None:
            if name not in tasks:
                tasks[name] = bar.add_task(name, total=total)
            bar.update(tasks[name], completed=done)

        result = run_replay(local, out_dir, settings, checkpoint=weights, config=config,
                            msg_dirs=msg_dir, device=device, threads=threads,
                            progress=progress, figure_format=figure_format.value,
                            model=local_only(model, "--model"), mcap=annotated)
    console.print(_table(result.report))
    timing = result.report["timing"]["per_step_ms"]
    console.print(
        f"per scored step: read {timing['read']:.2f} ms, decode {timing['decode']:.2f} ms, "
        f"render {timing['render']:.2f} ms, model {timing['model']:.2f} ms; "
        f"{timing['steps_per_s']:.1f} steps/s in all", highlight=False)
    console.print(f"wrote {where.shown(result.scores_csv)}, {where.shown(result.report_json)}, "
                  f"{len(result.timelines)} timeline(s) in "
                  f"{where.shown(result.out_dir / 'timelines')}", highlight=False, soft_wrap=True)
    for written in result.mcaps:
        console.print(f"wrote {where.shown(written)} (open it in Foxglove)", highlight=False,
                      soft_wrap=True)


def _trained_config(where: Any, weights: Path) -> Any:
    """The extraction config of the dataset a run trained from a URL read (its shards'
    metadata pulled, no arrays), else None (the run's recorded folder is read)."""
    from paad_data.api import recorded_dataset
    from paad_data.replay.run import dataset_config

    url, _ = recorded_dataset(weights)
    if url is None:
        return None
    return dataset_config(where.dataset(url, arrays=()))


def _table(report: dict[str, Any]) -> Table:
    """The paper's real-time table: per recording and detector, the counts and lead times."""
    s = report["settings"]
    table = Table(title=f"replay at {s['rate_hz']:g} Hz: alarm after {s['consecutive']} "
                        f"scores > {s['threshold']:g}, window {s['window_s']:g} s")
    for column in ("recording", "detector", "diseng.", "detected", "missed", "false",
                   "det. - false"):
        table.add_column(column, justify="left" if column in ("recording", "detector")
                         else "right", no_wrap=True)
    table.add_column("lead times (s)", overflow="fold")
    rows = [(r["name"], r["detectors"]) for r in report["recordings"]]
    rows.append(("[bold]all[/]", report["total"]))
    for i, (name, detectors) in enumerate(rows):
        for j, (detector, c) in enumerate(detectors.items()):
            table.add_row(
                name if j == 0 else "", detector, str(c["disengagements"]), str(c["detected"]),
                str(c["missed"]), str(c["false_detections"]), str(c["detected_minus_false"]),
                ", ".join(f"{v:.1f}" for v in c["lead_times_s"]) or "-",
                end_section=j == len(detectors) - 1 and i >= len(rows) - 2,
            )
    return table


def register(app: typer.Typer) -> None:
    app.command("replay")(replay)
