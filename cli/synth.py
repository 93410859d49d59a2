"""``paad-data synth``: write synthetic TerraSentia field recordings with ground truth."""

from __future__ import annotations

import time
from enum import StrEnum
from pathlib import Path

import typer
from paad_data.cli._common import console
from paad_data.cli._storage import local_only
from rich.table import Table

from paad_data.synth import read_truth, synthesize


class Format(StrEnum):
    BAG = "bag"
    ROS2 = "ros2"
    ROS2_MCAP = "ros2-mcap"
    MCAP = "mcap"
    MCAP_CDR = "mcap-cdr"


def synth(
    out_dir: Path = typer.Argument(
        ..., metavar="OUT_DIR", help="Folder to write the recordings into."
    ),
    days: int = typer.Option(7, "--days", min=1, help="Number of recording days."),
    recordings_per_day: int = typer.Option(
        1, "--recordings-per-day", min=1, help="Recordings per day."
    ),
    minutes: float = typer.Option(3.0, "--minutes", help="Length of each recording, minutes."),
    fmt: Format = typer.Option(Format.BAG, "--format", help="Recording format."),
    seed: int = typer.Option(0, "--seed", help="Seed: same seed, same recordings."),
    fault: list[str] = typer.Option(
        [], "--fault", metavar="FAULT",
        help="Inject a stream fault into every recording (repeatable): "
        "camera_freeze|lidar_blind|plan_stale|mode_flap:START_S:END_S, or "
        "clock_jump:AT_S:JUMP_S; listed in the truth sidecar (docs/health.md)."),
) -> None:
    """Write DAYS x RECORDINGS-PER-DAY simulated recordings (camera, LiDAR, MPC plan, drive
    mode), each with a <name>.truth.json of its failures, disengagements and occlusions."""
    from paad_data.paths import check_output_folder
    from paad_data.synth.faults import parse_fault

    out_dir = local_only(out_dir, "OUT_DIR") or out_dir
    check_output_folder(out_dir, "OUT_DIR")
    faults = [parse_fault(text) for text in fault]
    began = time.perf_counter()
    paths = synthesize(
        out_dir, days=days, recordings_per_day=recordings_per_day, minutes=minutes,
        fmt=fmt.value, seed=seed, faults=faults,
    )
    table = Table(title=f"{len(paths)} recording(s) in {out_dir}")
    for column in ("recording", "day", "failures", "near misses", "occlusions"):
        table.add_column(column, justify="left" if column in {"recording", "day"} else "right")
    for path in paths:
        truth = read_truth(path)
        table.add_row(
            path.name, truth["day"], str(len(truth["failures"])), str(len(truth["near_misses"])),
            str(len(truth["occlusions"])),
        )
    console.print(table)
    console.print(f"wrote {len(paths)} recording(s) in {time.perf_counter() - began:.1f} s")


def register(app: typer.Typer) -> None:
    app.command("synth")(synth)
