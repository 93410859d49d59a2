"""``paad-data train``: train PAAD on a dataset's split, writing a run folder."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import typer
from paad_data.cli._common import console, err_console

from paad_data import names
from paad_data.errors import UsageError
from paad_data.viz.plot import FigureFormat


def train(
    dataset: Path | None = typer.Option(
        None, "--dataset", help="Dataset folder (default ./dataset, or paad.toml's)."
    ),
    split: Path | None = typer.Option(
        None, "--split", help="Split folder with train.parquet and test.parquet "
        "(default DATASET/splits/default)."
    ),
    epochs: int | None = typer.Option(None, "--epochs", min=1, help="Epochs (default 20)."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
    seed: int = typer.Option(0, "--seed", help="Seed of weights, order, dropout and jitter."),
    backbone: str | None = typer.Option(
        None, "--backbone", help="resnet18 or tiny (default: resnet18 on a GPU, tiny on CPU)."
    ),
    backbone_weights: Path | None = typer.Option(
        None, "--backbone-weights", help="ResNet-18 state dict (torchvision names) to start from."
    ),
    freeze_backbone: bool = typer.Option(
        False, "--freeze-backbone", help="Keep the image backbone's weights fixed (the paper)."
    ),
    modalities: str = typer.Option(
        "camera,lidar", "--modalities",
        help="camera, lidar or camera,lidar; the path is always used.",
    ),
    fusion: str = typer.Option("attention", "--fusion", help="attention or mlp."),
    no_recon: bool = typer.Option(
        False, "--no-recon", help="Drop the LiDAR reconstruction and KL terms (ablation)."
    ),
    path_view: str = typer.Option("camera", "--path-view", help="camera or bev (ablation)."),
    batch_size: int = typer.Option(16, "--batch-size", min=1, help="Batch size."),
    lr: float = typer.Option(5e-4, "--lr", min=0.0, help="Adam learning rate."),
    alpha: float | None = typer.Option(
        None, "--alpha", min=0.0, help="Weight of the BCE term against the VAE terms (100)."
    ),
    no_jitter: bool = typer.Option(
        False, "--no-jitter", help="No colour jitter on training images."
    ),
    workers: int | None = typer.Option(
        None, "--workers", min=0, help="Loader workers (default: 1 on CPU, several on GPU)."
    ),
    loader: str = typer.Option(
        "auto", "--loader",
        help="Loader workers as threads or processes (auto: threads on CPU, processes on GPU).",
    ),
    resume: Path | None = typer.Option(
        None, "--resume", help="Continue the run in this folder (to --epochs, if given)."
    ),
    shuffle_labels: bool = typer.Option(False, "--shuffle-labels", hidden=True),
    output: Path | None = typer.Option(
        None, "-o", "--output", help="Run folder (default ./runs/<YYYYmmdd-HHMMSS>)."
    ),
    figure_format: FigureFormat = typer.Option(
        FigureFormat.PNG, "--figure-format",
        help="File format of the figures: png, pdf or svg (vector).",
    ),
) -> None:
    """Train PAAD; after each epoch, score the test (or val) split; keep best.pt and last.pt."""
    from paad_data.model.device import place
    from paad_data.model.distributed import ranks_from_env
    from paad_data.model.loss import DEFAULT_ALPHA
    from paad_data.model.network import ModelConfig
    from paad_data.model.train import default_run_dir, resume_config
    from paad_data.model.train import train as run_train
    from paad_data.model.train_config import DEFAULT_EPOCHS, TrainConfig

    main = ranks_from_env(os.environ).is_main  # under torchrun, rank 0 alone prints
    if resume is not None:
        config = resume_config(resume, epochs)
        run_dir = resume
        if main:
            console.print(f"resuming {run_dir} at epoch {_done(run_dir) + 1} of "
                          f"{config.epochs}", highlight=False)
    else:
        placement = place(device, backbone)
        if placement.note and main:
            err_console.print(f"paad-data: {placement.note}", highlight=False)
        if fusion not in ("attention", "mlp"):
            raise UsageError(f"--fusion {fusion}: use attention or mlp")
        if path_view not in ("camera", "bev"):
            raise UsageError(f"--path-view {path_view}: use camera or bev")
        if loader not in ("auto", "threads", "processes"):
            raise UsageError(f"--loader {loader}: use auto, threads or processes")
        model = ModelConfig(
            backbone=placement.backbone,
            modalities=tuple(m.strip() for m in modalities.split(",") if m.strip()),
            fusion=fusion,  # type: ignore[arg-type]
            recon=not no_recon, path_view=path_view,  # type: ignore[arg-type]
            freeze_backbone=freeze_backbone,
        )
        data_dir = dataset if dataset is not None else _default_dataset()
        config = TrainConfig(
            dataset=data_dir.resolve(),
            split=(split if split is not None else
                   data_dir / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME).resolve(),
            model=model, epochs=epochs or DEFAULT_EPOCHS, device=device, seed=seed,
            backbone_weights=backbone_weights, batch_size=batch_size, lr=lr,
            alpha=DEFAULT_ALPHA if alpha is None else alpha, workers=workers,
            jitter=not no_jitter, shuffle_labels=shuffle_labels, loader=loader,
        )
        run_dir = output if output is not None else default_run_dir()
        if (run_dir / "last.pt").exists():
            raise UsageError(f"{run_dir}: already holds a run; use --resume {run_dir} or "
                             "another -o")
    started = time.perf_counter()
    if not main:
        run_train(config, run_dir, None, resume=resume is not None,
                  figure_format=figure_format.value)
        return
    with _EpochBars(config.epochs) as bars:
        result = run_train(config, run_dir, bars, resume=resume is not None,
                           figure_format=figure_format.value)
    console.print(
        f"{result.run_dir}: best {result.history[-1].eval_split} PR-AUC "
        f"{result.best_pr_auc:.4f} (F1 {result.best_f1:.4f}) at epoch {result.best_epoch} of "
        f"{len(result.history)}, in {time.perf_counter() - started:.0f} s; "
        f"best.pt, last.pt, metrics.csv, {result.curve.name}",
        highlight=False, soft_wrap=True,
    )


def _default_dataset() -> Path:
    from paad_data.project import default_dataset_dir

    return default_dataset_dir()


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
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.epochs = epochs
        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn(),
            console=err_console, transient=True,
        )
        self.task: Any = None
        self.t0 = 0.0

    def __enter__(self) -> _EpochBars:
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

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
