"""``paad-data demo [WORKDIR]``: the end-to-end tour on synthetic recordings."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import typer
from paad_data.cli._common import console


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)


def demo(
    workdir: Path = typer.Argument(Path("demo"), metavar="WORKDIR", help="Work folder (created)."),
    days: int = typer.Option(7, min=2, help="Recording days to synthesise."),
    minutes: float = typer.Option(2.0, min=0.2, help="Minutes per recording."),
    epochs: int = typer.Option(6, min=1, help="Training epochs (tiny backbone, CPU)."),
    fmt: Literal["bag", "ros2", "ros2-mcap", "mcap", "mcap-cdr"] = typer.Option(
        "bag", "--format", help="Recording format to synthesise."
    ),
    seed: int = typer.Option(0, help="Seed of the synthetic field and of training."),
) -> None:
    """Synthesise field recordings, extract them, split by day, train briefly and evaluate."""
    from paad_data.demo import DemoSettings, run_demo

    settings = DemoSettings(days=days, minutes=minutes, epochs=epochs, fmt=fmt, seed=seed,
                            test_count=2 if days >= 4 else 1)

    def on_stage(stage: str, line: str) -> None:
        console.print(f"[bold]{stage:>8}[/bold]  {line}")

    from paad_data.cli._storage import local_only

    from paad_data.paths import check_output_folder

    workdir = local_only(workdir, "WORKDIR") or workdir
    check_output_folder(workdir, "WORKDIR")
    result = run_demo(workdir, settings, on_stage)
    console.print(
        f"[bold green]done[/bold green] in {result.seconds:.0f} s: test PR-AUC "
        f"{result.pr_auc:.3f}, F1 {result.f1:.3f}. Outputs: recordings {result.recordings}, "
        f"dataset {result.dataset}, splits {result.splits}, run {result.run_dir}"
    )
