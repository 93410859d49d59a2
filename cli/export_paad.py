"""``paad-data export-paad``: a dataset (or one split file of it) as the published PAAD
format, CSV plus PNG images, for the reference training code."""

from __future__ import annotations

import typer
from paad_data.cli._common import bars, console


def export_paad(
    dataset: str | None = typer.Argument(
        None, metavar="DATASET",
        help="Dataset folder or URL (default: paad.toml's [dataset] dir, else ./dataset)."
    ),
    split: str | None = typer.Option(
        None, "--split", help="Split file to export (e.g. DATASET/splits/default/train.parquet)."
    ),
    output: str = typer.Option(..., "--output", "-o", help="Folder or URL to write into."),
) -> None:
    """Write OUTPUT/labeled_data_<split>.csv and OUTPUT/images_<split>/ (all: whole dataset)."""
    from paad_data.cli._storage import session

    from paad_data.paths import check_output
    from paad_data.project import dataset_location

    check_output(output, "-o")
    where = session()
    local = where.dataset(dataset_location(dataset))
    from rich.progress import TextColumn, TimeElapsedColumn

    from paad_data.interop.exporter import export_paad as run_export
    from paad_data.paths import require_split_file

    split_file = where.input(split) if split else None
    if split_file is not None:
        require_split_file(split_file, shown=where.shown(split))

    with bars(TextColumn("{task.description}"), TextColumn("{task.completed} rows"),
              TimeElapsedColumn()) as bar:
        task = bar.add_task("export", total=None)
        result = run_export(
            local, where.output(output), split_file=split_file,
            progress=lambda n: bar.update(task, completed=n) if n % 64 == 0 else None,
        )
    console.print(f"wrote {where.shown(result.csv)}: {result.n_rows} rows "
                  f"({result.n_mirrored} mirrored), images in {where.shown(result.images_dir)}",
                  highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("export-paad")(export_paad)
