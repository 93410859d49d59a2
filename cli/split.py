"""``paad-data split``: train/test(/val) split files by recording day, with class balance."""

from __future__ import annotations

from typing import Any

import typer
from paad_data.cli._common import console
from rich.table import Table

from paad_data import names
from paad_data.errors import UsageError
from paad_data.splitting.balance import Balance


def _days(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    return tuple(d.strip() for d in text.split(",") if d.strip())


def summary_table(title: str, summary: dict[str, Any]) -> Table:
    """Per split and per day: recordings, datapoints and anomalous, before and after balance."""
    table = Table(title=title)
    for column in ("split", "day", "recs", "points", "anom."):
        table.add_column(column, justify="left" if column in {"split", "day"} else "right")
    for column in ("used", "anom. used", "mirrored"):
        table.add_column(column, justify="right")
    for split, info in summary["splits"].items():
        before, after = info["before"], info["after"]
        for day, b in before["days"].items():
            a = after["days"].get(day, {"datapoints": 0, "anomalous": 0, "mirrored": 0})
            table.add_row(
                split, day, str(b["recordings"]), str(b["datapoints"]), str(b["anomalous"]),
                str(a["datapoints"]), str(a["anomalous"]), str(a["mirrored"]),
            )
        table.add_row(
            f"[bold]{split}[/]", "[bold]all[/]", str(before["recordings"]),
            str(before["datapoints"]), str(before["anomalous"]), str(after["datapoints"]),
            str(after["anomalous"]), str(after["mirrored"]), end_section=True,
        )
    return table


def split(
    dataset: str | None = typer.Argument(
        None, metavar="DATASET",
        help="Dataset folder or URL (default: paad.toml's [dataset] dir, else ./dataset)."
    ),
    by_day: bool = typer.Option(False, "--by-day", help="Split by recording day (required)."),
    test_days: str | None = typer.Option(None, "--test-days", help="Test days, D1,D2,..."),
    test_count: int | None = typer.Option(
        None, "--test-count", help="Hold out the last N days for test (default 2; 1 with 2-3 days)."
    ),
    val_days: str | None = typer.Option(None, "--val-days", help="Validation days, D1,D2,..."),
    tz: str = typer.Option("UTC", "--tz", help="Time zone of the recording days (IANA name)."),
    balance: Balance = typer.Option(
        Balance.PAAD, "--balance", help="Training balance: paad, none or weights."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the normal under-sampling."),
    folds: bool = typer.Option(False, "--folds", help="Leave-one-day-out: one folder per day."),
    name: str = typer.Option(names.DEFAULT_SPLIT_NAME, "--name", help="Split folder name."),
    output: str | None = typer.Option(
        None, "-o", "--output", help="Splits folder or URL (default DATASET/splits); writes "
        "OUTPUT/NAME."
    ),
) -> None:
    """Write DATASET/splits/NAME/{train,test,val}.parquet and summary.json: no day in two splits."""
    from paad_data.api import split as run_split

    if not by_day:
        raise UsageError("only day splits are supported: add --by-day")
    from paad_data.paths import check_output
    from paad_data.project import dataset_location
    from paad_data.storage.location import join

    check_output(output if output is not None
                 else join(str(dataset_location(dataset)), names.SPLITS_DIR), "-o")
    result = run_split(dataset, test_days=_days(test_days), test_count=test_count,
                       val_days=_days(val_days) or (), tz=tz,
                       balance=balance.value, seed=seed, folds=folds, name=name,
                       splits_dir=output)
    shown = _shown_folder(dataset, output, name) or str(result.folder)
    for sub, summary in result.summaries.items():
        # Its warnings (a split with no anomalous datapoint) were logged on stderr as found.
        console.print(summary_table(f"{shown}/{sub}" if sub else shown, summary))
    console.print(f"wrote {shown}", highlight=False, soft_wrap=True)


def _shown_folder(dataset: str | None, output: str | None, name: str) -> str | None:
    """The split folder's URL where the splits went to object storage (the local copy
    they were written in is gone), else None."""
    from paad_data.project import dataset_location
    from paad_data.storage.location import is_url, join, redact

    if output is not None:
        return redact(join(output, name)) if is_url(output) else None
    where = dataset_location(dataset)
    return redact(join(str(where), names.SPLITS_DIR, name)) if is_url(where) else None


def register(app: typer.Typer) -> None:
    app.command("split")(split)
