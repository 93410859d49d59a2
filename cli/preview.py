"""``paad-data preview``: a grid of datapoints of a dataset, or what extraction would make
at one moment of a recording (``--at SECONDS``)."""

from __future__ import annotations

from pathlib import Path

import typer
from paad_data.cli._common import console


def preview(
    target: str = typer.Argument(
        ..., metavar="TARGET",
        help="A dataset folder, or a recording (with --at SECONDS); a path or a URL."
    ),
    output: str = typer.Option(
        ..., "--output", "-o", help="Picture to write (.png): a path or a URL (uploaded)."
    ),
    split: str | None = typer.Option(None, "--split", help="Draw from this split file."),
    n: int = typer.Option(16, "--n", help="How many datapoints."),
    anomalous: bool = typer.Option(False, "--anomalous", help="Only anomalous datapoints."),
    normal: bool = typer.Option(False, "--normal", help="Only normal datapoints."),
    seed: int = typer.Option(0, "--seed", help="Seed of the choice of datapoints."),
    cols: int | None = typer.Option(None, "--cols", min=1, help="Tiles per row."),
    scale: float = typer.Option(1.0, "--scale", help="Resize the picture by this factor."),
    at: float | None = typer.Option(
        None, "--at", help="Recording mode: seconds from the recording's start."
    ),
    config_file: Path | None = typer.Option(
        None, "--config", help="Extraction config (TOML), for --at."
    ),
    msg_dir: list[Path] = typer.Option(
        [], "--msg-dir", metavar="DIR",
        help="Folder of .msg definitions for custom types (repeatable), for --at."
    ),
) -> None:
    """Draw datapoints: camera image with the path (green to red by label), LiDAR from above."""
    from paad_data.cli._storage import session

    from paad_data.config import load_config
    from paad_data.errors import UsageError
    from paad_data.paths import check_output, require_split_file
    from paad_data.viz.preview import Which, preview_dataset

    check_output(output, "-o", file=True)
    where = session()
    picture = where.output_file(output)  # a URL: drawn locally, uploaded as the command ends
    if at is not None:
        source = where.recording(target)
        from paad_data import names
        from paad_data.viz.frame import preview_frame, seconds_after

        if source.is_dir() and (source / names.INDEX_FILE).is_file():
            raise UsageError(f"{where.shown(target)} is a dataset: --at takes a recording")
        frame = preview_frame(source, at, picture, config=load_config(config_file),
                              msg_dirs=msg_dir, scale=scale)
        t_s = seconds_after(frame.tick_ns, frame.start_ns)
        console.print(f"wrote {where.shown(picture)}: the datapoint at {t_s:.2f} s of "
                      f"{where.shown(target)}",
                      highlight=False, soft_wrap=True)
        return
    if anomalous and normal:
        raise UsageError("--anomalous and --normal exclude each other")
    folder = where.dataset(target)
    if folder.is_file():
        raise UsageError(f"{where.shown(target)} is a file: a recording needs --at SECONDS")
    which = Which.ANOMALOUS if anomalous else Which.NORMAL if normal else Which.ANY
    split_file = where.input(split) if split else None
    if split_file is not None:
        require_split_file(split_file, shown=where.shown(split))
    result = preview_dataset(folder, picture, split_file=split_file,
                             n=n, which=which, seed=seed, cols=cols, scale=scale)
    console.print(f"wrote {where.shown(result.path)}: {len(result.rows)} datapoints, "
                  f"{result.size[0]} x {result.size[1]} px", highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("preview")(preview)
