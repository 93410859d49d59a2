"""``paad-data train``: train PAAD on a dataset's split, writing a run folder."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Literal

import typer
from paad_data.cli._common import bars, console, err_console

from paad_data.viz.plot import FigureFormat


def train(
    dataset: str | None = typer.Option(
        None, "--dataset", help="Dataset folder or URL (default ./dataset, or paad.toml's)."
    ),
    split: str | None = typer.Option(
        None, "--split", help="Split folder with train.parquet and test.parquet "
        "(default DATASET/splits/default)."
    ),
    arch: Literal["paad", "resnet18-1x1", "tiny"] = typer.Option(
        "paad", "--arch", help="paad (the authors' network), resnet18-1x1 or tiny (CPU variant)."
    ),
    recipe: Literal["paper", "scratch"] | None = typer.Option(
        None, "--recipe", help="paper or scratch (default: paper for --arch paad, else scratch)."
    ),
    epochs: int | None = typer.Option(None, "--epochs", min=1, help="Epochs (paper: 50)."),
    device: Literal["auto", "cpu", "cuda"] = typer.Option(
        "auto", "--device", help="Where to train (auto: a CUDA GPU where torch sees one)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of weights, order, dropout and jitter."),
    init_from: Path | None = typer.Option(
        None, "--init-from", help="Start from the authors' row-following checkpoint, their "
        "trained PAAD state dict, or a paad-data checkpoint."
    ),
    backbone_weights: Path | None = typer.Option(
        None, "--backbone-weights", help="A ResNet-18 trunk to start from (torchvision names, "
        "or the trunk of an authors' file)."
    ),
    freeze: bool | None = typer.Option(
        None, "--freeze/--unfreeze", help="Keep the trunk (and paad's conv) fixed "
        "(default: the recipe's; paper: frozen)."
    ),
    bn_frozen: bool | None = typer.Option(
        None, "--bn-frozen/--bn-train", help="Frozen part's BatchNorm on its running statistics, "
        "or updating them as the reference does (default)."
    ),
    modalities: str = typer.Option(
        "camera,lidar", "--modalities",
        help="camera, lidar or camera,lidar; the path is always used.",
    ),
    fusion: Literal["attention", "mlp"] = typer.Option(
        "attention", "--fusion", help="The reference's 2-token attention, or an MLP (ablation)."
    ),
    no_recon: bool = typer.Option(
        False, "--no-recon", help="Drop the LiDAR reconstruction and KL terms (ablation)."
    ),
    path_view: Literal["camera", "bev"] = typer.Option(
        "camera", "--path-view", help="The path in the camera view, or from above (ablation)."
    ),
    batch_size: int | None = typer.Option(None, "--batch-size", min=1, help="Batch size (16)."),
    lr: float | None = typer.Option(None, "--lr", min=0.0, help="Adam learning rate (5e-4)."),
    weight_decay: float | None = typer.Option(
        None, "--weight-decay", min=0.0, help="Adam weight decay (1.5e-4)."
    ),
    alpha: float | None = typer.Option(
        None, "--alpha", min=0.0, help="Weight of the BCE summed over the steps (paper: 0.01 x "
        "batches per epoch; scratch: 10)."
    ),
    amp: bool = typer.Option(
        False, "--amp", help="bf16 mixed precision in training on CUDA (evaluation stays float32)."
    ),
    no_jitter: bool = typer.Option(
        False, "--no-jitter", help="No colour jitter on training images."
    ),
    workers: int | None = typer.Option(
        None, "--workers", min=0, help="Loader workers (default: 1 on CPU, several on GPU)."
    ),
    loader: Literal["auto", "threads", "processes"] = typer.Option(
        "auto", "--loader",
        help="Loader workers as threads or processes (auto: threads on CPU, processes on GPU).",
    ),
    shuffle: Literal["uniform", "chunks"] = typer.Option(
        "uniform", "--shuffle",
        help="Training order: uniform (every row at random; chunks cached in memory) or "
        "chunks (chunk order and a row buffer, for datasets larger than the cache).",
    ),
    cache_mb: int = typer.Option(
        4096, "--cache-mb", min=1, help="Memory for cached chunks with --shuffle uniform (MB)."
    ),
    resume: str | None = typer.Option(
        None, "--resume", help="Continue the run in this folder (to --epochs, if given)."
    ),
    output: str | None = typer.Option(
        None, "-o", "--output", help="Run folder or URL (default ./runs/<YYYYmmdd-HHMMSS>)."
    ),
    cache: Path | None = typer.Option(
        None, "--cache", help="With a dataset URL: keep its shards here and download only "
        "what changed next time (default: a temporary copy for the run)."
    ),
    figure_format: FigureFormat = typer.Option(
        FigureFormat.PNG, "--figure-format",
        help="File format of the figures: png, pdf or svg (vector).",
    ),
) -> None:
    """Train PAAD; after each epoch, score the test (or val) split; keep best.pt and last.pt."""
    from paad_data.cli._storage import local_only, session

    from paad_data.api import train_config
    from paad_data.errors import caused_by_interrupt
    from paad_data.model.device import place
    from paad_data.model.distributed import ranks_from_env
    from paad_data.paths import check_output

    main = ranks_from_env(os.environ).is_main  # under torchrun, rank 0 alone prints
    if resume is None and output is None:
        from paad_data.model.train import default_run_dir

        output = str(default_run_dir())
    check_output(output, "-o")
    check_output(resume, "--resume")
    where = session()  # URLs: the dataset pulled, the run folder uploaded as it ends
    if resume is not None:
        from paad_data.model.train import resume_config

        run_dir = where.output(resume, pull=True)
        total = resume_config(run_dir, epochs).epochs
        if main:
            console.print(f"resuming {where.shown(resume)} at epoch {_done(run_dir) + 1} of "
                          f"{total}",
                          highlight=False)
        config = None
    else:
        mods = tuple(m.strip() for m in modalities.split(",") if m.strip())
        config = train_config(
            dataset, split, arch=arch, recipe=recipe, device=device, seed=seed,
            modalities=mods, fusion=fusion, recon=not no_recon, path_view=path_view,
            init_from=init_from, backbone_weights=backbone_weights, freeze=freeze,
            bn_frozen=bn_frozen, amp=amp, jitter=not no_jitter, workers=workers,
            loader=loader, shuffle=shuffle, cache_mb=cache_mb, epochs=epochs,
            batch_size=batch_size, lr=lr, weight_decay=weight_decay, alpha=alpha,
            cache=local_only(cache, "--cache"), locations=where,
        )
        total = config.epochs
        if main:
            err_console.print(f"paad-data: {_describe(config)}", highlight=False,
                              soft_wrap=True)
            if (place(device, "tiny" if arch == "tiny" else "resnet18").device.type == "cpu"
                    and arch != "tiny" and "camera" in mods):
                err_console.print(
                    f"paad-data: no GPU in use: the {arch} architecture's ResNet-18 runs on "
                    "the CPU (an epoch of a real dataset takes hours; --arch tiny trains the "
                    "small CPU variant)", highlight=False, soft_wrap=True)
    from paad_data.api import train as run_train

    started = time.perf_counter()
    run: dict[str, Any] = {"config": config, "output": output,
                           "resume": run_dir if resume is not None else None,
                           "epochs": epochs if resume is not None else None,
                           "figure_format": figure_format.value, "locations": where}
    if not main:
        run_train(**run)
        return
    note = None
    try:
        with _EpochBars(total) as bars:
            result = run_train(**run, progress=bars)
    except (KeyboardInterrupt, Exception) as err:  # or one a library turned into its own
        if not caused_by_interrupt(err):
            raise
        note = _resume_note(where, run_dir if resume is not None else output, total)
    if note is not None:
        # Raised here, past the except, so that no traceback keeps the interrupted frames:
        # the loader's generator in them is closed now and stops its threads, which would
        # otherwise still run while the interpreter shuts down (a fatal error there).
        import gc

        from paad_data.cli.main import Interrupted

        gc.collect()
        raise Interrupted(note)
    console.print(
        f"{where.shown(result.run_dir)}: best {result.history[-1].eval_split} PR-AUC "
        f"{result.best_pr_auc:.4f} (F1 {result.best_f1:.4f}) at epoch {result.best_epoch} of "
        f"{len(result.history)}, in {time.perf_counter() - started:.0f} s; "
        f"best.pt, last.pt, metrics.csv, {result.curve.name}",
        highlight=False, soft_wrap=True,
    )


def _resume_note(where: Any, folder: Any, total: int) -> str:
    """How to go on after Ctrl-C: the run folder keeps the last finished epoch."""
    from paad_data.storage.location import is_url

    shown = where.shown(folder)
    if is_url(folder):
        return (f"{shown} keeps the epochs finished (last.pt, uploaded); continue with "
                f"`paad-data train --resume {shown}`")
    local = Path(folder)
    if not (local / "last.pt").is_file():
        return f"no epoch finished, so {shown} holds nothing to resume; run the command again"
    return (f"{shown} keeps epoch {_done(local)} of {total} (last.pt); continue with "
            f"`paad-data train --resume {shown}`")


def _describe(config: Any) -> str:
    """One line: the architecture and the recipe's settings as resolved."""
    model = config.model
    alpha = ("0.01 x batches per epoch" if config.alpha is None else f"{config.alpha:g}")
    if not model.freeze_backbone or "camera" not in model.modalities:
        frozen = "nothing frozen"
    else:
        part = "trunk and conv" if model.arch == "paad" else "trunk"
        frozen = f"{part} frozen (BatchNorm {'fixed' if model.bn_frozen else 'updating'})"
    return (f"arch {model.arch}, recipe {config.recipe}: {config.epochs} epochs, batch "
            f"{config.batch_size}, Adam {config.lr:g} (weight decay {config.weight_decay:g}), "
            f"alpha {alpha} on the summed step BCE, {frozen}"
            f"{', bf16 training' if config.amp else ''}")


def _done(run_dir: Path) -> int:
    import csv

    path = run_dir / "metrics.csv"
    if not path.is_file():
        return 0
    with path.open(encoding="utf-8") as f:
        return sum(1 for _ in csv.DictReader(f))


class _EpochBars:
    """A rich bar per epoch phase (train, then test/val), and a line of scores per epoch."""

    def __init__(self, epochs: int) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.epochs = epochs
        self.progress = bars(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn(),
        )
        self.task: Any = None
        self.t0 = 0.0

    def __enter__(self) -> _EpochBars:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.progress.__exit__(*exc)

    def start(self, phase: str, epoch: int, total: int) -> None:
        if self.task is not None:
            self.progress.remove_task(self.task)
        self.t0 = time.perf_counter()
        self.task = self.progress.add_task(f"epoch {epoch}/{self.epochs} {phase}", total=total,
                                           rate="")

    def advance(self, n: int) -> None:
        task = self.progress.tasks[-1]
        rate = (task.completed + n) / max(time.perf_counter() - self.t0, 1e-6)
        self.progress.update(self.task, advance=n, rate=f"{rate:,.0f} samples/s")

    def epoch_done(self, record: Any) -> None:
        self.progress.console.print(
            f"epoch {record.epoch}: loss {record.loss:.3f} (BCE {record.bce:.4f}, recon "
            f"{record.recon:.2f}, KL {record.kl:.2f}); {record.eval_split} PR-AUC "
            f"{record.pr_auc:.4f}, F1 {record.f1:.4f}; {record.samples_per_s:,.0f} samples/s",
            highlight=False,
        )


def register(app: typer.Typer) -> None:
    app.command("train")(train)
