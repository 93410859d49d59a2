"""``paad-data import-paad``: the published PAAD CSV + images into a paad-data dataset."""

from __future__ import annotations

from pathlib import Path

import typer
from paad_data.cli._common import bars, console

from paad_data import names


def import_paad(
    csv_file: str = typer.Argument(
        ..., metavar="CSV_FILE", help="The published CSV (labeled_data_*.csv)."
    ),
    images_dir: str = typer.Argument(
        ..., metavar="IMAGES_DIR", help="Folder of the images the CSV names."
    ),
    output: str | None = typer.Option(
        None, "--output", "-o", help="Dataset folder or URL (default ./dataset, or paad.toml's)."
    ),
    split_name: str | None = typer.Option(
        None, "--split-name",
        help="train or test: also write splits/published/<name>.parquet (the published "
             "partition, once both CSVs are imported into one dataset).",
    ),
    skip_bad: bool = typer.Option(
        False, "--skip-bad", help="Skip (and count) rows that do not parse, instead of failing."
    ),
    config_file: Path | None = typer.Option(
        None, "--config", help="Extraction config (TOML): camera and chunk settings."
    ),
) -> None:
    """Import CSV_FILE and IMAGES_DIR as one shard; bad rows are reported by line number."""
    from paad_data.cli._storage import session
    from rich.progress import TextColumn, TimeElapsedColumn

    from paad_data.config import load_config
    from paad_data.interop.importer import import_paad as run_import
    from paad_data.paths import check_output
    from paad_data.project import dataset_location

    check_output(dataset_location(output), "-o")
    where = session()
    dataset = where.dataset(dataset_location(output), write=True)
    csv_path, images = where.input(csv_file), where.input(images_dir)
    with bars(TextColumn("{task.description}"), TextColumn("{task.completed} rows"),
              TimeElapsedColumn()) as bar:
        task = bar.add_task(csv_path.name, total=None)
        result = run_import(
            csv_path, images, dataset, split_name=split_name, skip_bad=skip_bad,
            config=load_config(config_file),
            progress=lambda n: bar.update(task, completed=n) if n % 64 == 0 else None,
        )
    where.commit()
    line = (f"{where.shown(result.csv)}: {result.n_samples} datapoints "
            f"({result.n_anomalous} anomalous) "
            f"into shard {result.shard}, day {result.day} (placeholder)")
    if result.skipped_lines:
        shown = ", ".join(map(str, result.skipped_lines[:10]))
        line += f"; skipped {len(result.skipped_lines)} bad row(s): line(s) {shown}"
    console.print(line, highlight=False, soft_wrap=True)
    if result.split_folder is not None:
        console.print(f"wrote {where.shown(result.split_folder)} "
                      f"({names.PUBLISHED_SPLIT_NAME} partition)",
                      highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("import-paad")(import_paad)
