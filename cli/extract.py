"""``paad-data extract``: recordings to a dataset of aligned, labelled 3 Hz samples."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Literal

import typer
from paad_data.cli._common import bars, console, err_console

from paad_data.config import config_to_toml, load_config


def extract(
    recordings: list[str] = typer.Argument(
        None, metavar="RECORDINGS",
        help="Recordings (ROS1 .bag, ROS2 bag folders, .mcap) or folders holding them; "
        "paths or URLs (s3://, gs://, https://, ...)."
    ),
    output: str | None = typer.Option(
        None, "--output", "-o", help="Dataset folder or URL (default ./dataset, or paad.toml's)."
    ),
    config_file: Path | None = typer.Option(None, "--config", help="Extraction config (TOML)."),
    msg_dir: list[Path] = typer.Option(
        [], "--msg-dir", metavar="DIR",
        help="Folder of .msg definitions for custom types (repeatable)."
    ),
    workers: int | None = typer.Option(
        None, "--workers", min=1, help="Parallel processes (default: one per core)."
    ),
    force: bool = typer.Option(False, "--force", help="Extract again even if unchanged."),
    executor: Literal["local", "dask"] = typer.Option(
        "local", "--executor", help="local (process pool) or dask (a Dask cluster; needs the "
        "dask extra)."
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask scheduler address (default: start a LocalCluster of "
        "--workers processes)."
    ),
    intrinsics: Literal["config", "camera-info"] | None = typer.Option(
        None, "--intrinsics", help="Where the camera intrinsics come from (default: the "
        "config's camera.intrinsics)."
    ),
    print_config: bool = typer.Option(
        False, "--print-config", help="Print the default config as TOML and exit."
    ),
) -> None:
    """Extract RECORDINGS into DATASET/shards and rebuild DATASET/index.parquet."""
    from paad_data.cli._cluster import ClusterLine

    from paad_data.api import extract as run_extract
    from paad_data.errors import IncompleteRunError, UsageError, caused_by_interrupt
    from paad_data.paths import check_output
    from paad_data.project import dataset_location

    if print_config:
        typer.echo(config_to_toml(load_config(config_file)), nl=False)
        return
    if not recordings:
        raise UsageError("no recording given: `paad-data extract RECORDING... [-o DATASET]`")
    dataset = dataset_location(output)
    check_output(dataset, "-o")
    started = time.perf_counter()
    incomplete: IncompleteRunError | None = None
    with _ProgressView() as view:
        try:
            results = run_extract(
                recordings, dataset, config_file, msg_dirs=msg_dir, workers=workers,
                force=force, intrinsics=intrinsics, executor=executor, scheduler=scheduler,
                progress=view.update, on_cluster_status=ClusterLine(view.progress),
            )
        except IncompleteRunError as err:
            incomplete, results = err, list(err.completed)  # type: ignore[arg-type]
        except (KeyboardInterrupt, Exception) as err:  # also one a library turned into its own
            if not caused_by_interrupt(err):
                raise
            from paad_data.cli.main import Interrupted

            raise Interrupted(interrupted_note(recordings, dataset)) from None
    total = 0
    for r in results:
        total += r.n_samples
        drops = ", ".join(f"{k} {v}" for k, v in r.drops.items()) or "none"
        skips = ", ".join(f"{k} {v}" for k, v in r.skips.items())
        if r.copy_of:
            console.print(f"{r.recording}: the same content as {r.copy_of}: no shard of "
                          "its own (its samples are that recording's)", highlight=False,
                          soft_wrap=True, markup=False)
            continue
        state = "unchanged" if r.up_to_date else "extracted"
        line = f"{r.recording}: {state}: {r.n_samples} samples (dropped: {drops}"
        line += f"; skipped: {skips})" if skips else ")"
        if r.health:
            line += f"; {r.health}"
        console.print(line, highlight=False, soft_wrap=True)
    console.print(
        f"{dataset}: {total} samples from {len(results)} recording(s) in "
        f"{time.perf_counter() - started:.1f} s", highlight=False, soft_wrap=True,
    )
    if incomplete is not None:  # each failure once: listed here, counted in the error line
        from paad_data.storage.location import text

        for failure in incomplete.failed:
            err_console.print(f"{failure.recording}: failed: {failure.error}",  # type: ignore[attr-defined]
                              highlight=False, soft_wrap=True, markup=False)
        failed = len(incomplete.failed)
        raise IncompleteRunError(
            f"{text(dataset)}: {failed} of {failed + len(results)} recording(s) failed (listed "
            f"above), the index holds the other {len(results)}; fix them and rerun (done ones "
            "are kept)", completed=incomplete.completed, failed=incomplete.failed) from None


def interrupted_note(recordings: list[str], dataset: object) -> str:
    """What an interrupted extraction kept: the index lists the recordings whose shards
    completed (the library rebuilds it as it stops) and dataset.json the others
    (``left_out``, which validate warns about); the line says so, and how to finish."""
    from paad_data.extraction.plan import existing_shards
    from paad_data.extraction.shard import recording_key
    from paad_data.recording.remote import locations
    from paad_data.storage.location import is_url

    finish = "rerun the same command to finish (what is done is kept)"
    if is_url(dataset):
        return f"the dataset holds the shards committed so far; {finish}"
    try:
        paths = locations(recordings)
        done = existing_shards(Path(str(dataset)))
    except Exception:  # a count is a courtesy; the advice stands without it
        return finish
    n = sum(recording_key(p) in done for p in paths)
    return (f"{n} of {len(paths)} recordings extracted (dataset.json lists the others as "
            f"left out until a run finishes them); {finish}")


MIN_RATE_S = 0.5  # a rate over less time than this is timer noise, not speed


def rate_text(messages: int, elapsed_s: float) -> str:
    """``messages`` per second over ``elapsed_s``, or "-" while too little time has passed."""
    if messages <= 0 or elapsed_s < MIN_RATE_S:
        return "-"
    return f"{messages / elapsed_s:,.0f}"


class _ProgressView:
    """Rich progress bars: one per recording and one overall (messages, samples, msg/s).

    A recording's first update comes after some messages were already read, at a time the
    view does not know; its rate counts from that update on. The overall rate counts from
    the start of the run.
    """

    def __init__(self) -> None:
        from rich.progress import BarColumn, TextColumn, TimeElapsedColumn

        self.progress = bars(
            TextColumn("{task.description}"), BarColumn(),
            TextColumn("{task.fields[samples]} samples"), TextColumn("{task.fields[rate]} msg/s"),
            TimeElapsedColumn(), transient=False,
        )
        # Per recording: its task id (rich's TaskID, an int), first update's time, count.
        self.tasks: dict[str, tuple[Any, float, int]] = {}
        self.overall = self.progress.add_task("all", total=None, samples=0, rate="-")
        self.counts: dict[str, tuple[int, int]] = {}
        self.started = time.perf_counter()

    def __enter__(self) -> _ProgressView:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.progress.__exit__(*exc)  # failed: cleared, so that the error line stands alone

    def update(self, status: object) -> None:
        name = status.recording  # type: ignore[attr-defined]
        now = time.perf_counter()
        messages, samples = status.messages, status.samples  # type: ignore[attr-defined]
        if name not in self.tasks:
            task = self.progress.add_task(name, total=status.total_messages or None,  # type: ignore[attr-defined]
                                          samples=0, rate="-")
            self.tasks[name] = (task, now, messages)
        task, t0, m0 = self.tasks[name]
        self.progress.update(task, completed=messages, samples=samples,
                             rate=rate_text(messages - m0, now - t0))
        self.counts[name] = (messages, samples)
        all_msgs = sum(m for m, _ in self.counts.values())
        all_samples = sum(s for _, s in self.counts.values())
        self.progress.update(self.overall, completed=all_msgs, samples=all_samples,
                             rate=rate_text(all_msgs, now - self.started))


def register(app: typer.Typer) -> None:
    app.command("extract")(extract)
