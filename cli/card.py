"""``paad-data card``: write DATASET/README.md, a dataset card with a timeline and a preview."""

from __future__ import annotations

import typer
from paad_data.cli._common import console

from paad_data.viz.plot import FigureFormat


def card(
    dataset: str | None = typer.Argument(
        None, metavar="DATASET",
        help="Dataset folder or URL (default: paad.toml's [dataset] dir, else ./dataset)."
    ),
    n_preview: int = typer.Option(8, "--n", min=0, help="Datapoints in the preview (0: none)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the preview's choice of datapoints."),
    no_reread: bool = typer.Option(
        False, "--no-reread", help="Do not re-read the recordings' drive mode; use the shards."
    ),
    figure_format: FigureFormat = typer.Option(
        FigureFormat.PNG, "--figure-format",
        help="File format of the timeline and the health plots: png, pdf or svg (the preview "
        "is an image: PNG)."
    ),
) -> None:
    """Write DATASET/README.md (sources, config, counts per day) with its pictures in card/."""
    from paad_data.cli._storage import session

    from paad_data import names
    from paad_data.paths import check_output_folder
    from paad_data.project import dataset_location
    from paad_data.store.atomic import check_output_file

    where = session()
    local = where.dataset(dataset_location(dataset), write=True)
    # The card's folder and README.md are written last: checked first.
    check_output_folder(local / names.CARD_DIR, "DATASET")
    check_output_file(local / names.CARD_FILE, "DATASET")
    from paad_data.viz.card import SOURCE_RECORDING, write_card

    result = write_card(local, n_preview=n_preview, seed=seed, reread=not no_reread,
                        figure_format=figure_format.value)
    where.commit()
    reread = sum(1 for s in result.timeline_sources.values() if s == SOURCE_RECORDING)
    console.print(f"wrote {where.shown(result.readme)} (timeline: {reread} of "
                  f"{len(result.timeline_sources)} recording(s) re-read)",
                  highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("card")(card)
