"""``paad-data evaluate``: F1 at 0.5 and PR-AUC of a checkpoint on a split, per day."""

from __future__ import annotations

import json
import math
from typing import Literal

import typer
from paad_data.cli._common import console
from rich.table import Table

from paad_data.viz.plot import FigureFormat


def evaluate(
    checkpoint: str = typer.Argument(
        ..., metavar="CHECKPOINT",
        help="A checkpoint: RUN_DIR/best.pt or last.pt, or the authors' trained PAAD file."
    ),
    split: str = typer.Option(
        ..., "--split", help="Split file to score, e.g. DATASET/splits/default/test.parquet."
    ),
    dataset: str | None = typer.Option(
        None, "--dataset", help="Dataset folder (default: the one the run trained on; for "
        "the authors' file, the one holding the split file)."
    ),
    arch: Literal["paad", "resnet18-1x1", "tiny"] | None = typer.Option(
        None, "--arch", help="The checkpoint's architecture (checked; the authors' file: paad)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON on stdout."),
    device: Literal["auto", "cpu", "cuda"] = typer.Option(
        "auto", "--device", help="Where to score (auto: a CUDA GPU where torch sees one)."
    ),
    output: str | None = typer.Option(
        None, "-o", "--output", help="Report folder (default RUN_DIR/eval-<split name>)."
    ),
    figure_format: FigureFormat = typer.Option(
        FigureFormat.PNG, "--figure-format",
        help="File format of the figures: png, pdf or svg (vector).",
    ),
) -> None:
    """Score SPLIT over every (datapoint, step); write predictions, PR curve, score density."""
    from paad_data.cli._storage import session

    from paad_data.api import evaluate as run_evaluate
    from paad_data.model.evaluate import json_safe

    where = session()  # URLs: pulled; the report folder uploaded as the command ends
    result = run_evaluate(checkpoint, split, dataset=dataset, output=output, device=device,
                          figure_format=figure_format.value, arch=arch, locations=where)
    if as_json:
        typer.echo(where.shown_text(json.dumps(json_safe(result.to_dict()), indent=2)))
        return
    table = Table(title=f"{where.shown(checkpoint)} on {where.shown(split)}")
    for column in ("day", "datapoints", "anomalous", "failure steps", "F1 at 0.5", "PR-AUC"):
        table.add_column(column, justify="left" if column == "day" else "right")
    for i, s in enumerate(result.scores):
        last = i == len(result.scores) - 1
        table.add_row(
            f"[bold]{s.name}[/]" if last else s.name, str(s.datapoints), str(s.anomalous),
            str(s.positive_steps), _num(s.f1), _num(s.pr_auc),
            end_section=i == len(result.scores) - 2,
        )
    console.print(table)
    console.print(f"wrote {where.shown(result.predictions)}, {where.shown(result.report)}, "
                  f"{result.pr_curve.name}, "
                  f"{result.density.name}", highlight=False, soft_wrap=True)


def _num(value: float) -> str:
    return f"{value:.4f}" if math.isfinite(value) else "n/a"


def register(app: typer.Typer) -> None:
    app.command("evaluate")(evaluate)
