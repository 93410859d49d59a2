"""The end-to-end tour behind README command 1: synthetic recordings -> dataset -> splits ->
a short CPU training run -> evaluation, in one work folder.

Each stage calls the same library function as its command; ``on_stage`` receives one
summary line per stage. torch is imported only when the training stage starts.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from paad_data import names
from paad_data.errors import UsageError

if TYPE_CHECKING:
    from paad_data.model.evaluate import EvalResult
    from paad_data.model.train import TrainResult


@dataclass(frozen=True)
class DemoSettings:
    """The sizes of the tour: small enough for a 2-core laptop, big enough to learn."""

    days: int = 7
    recordings_per_day: int = 1
    minutes: float = 2.0
    fmt: str = "bag"
    seed: int = 0
    epochs: int = 6
    test_count: int = 2


@dataclass(frozen=True)
class DemoResult:
    workdir: Path
    recordings: Path
    dataset: Path
    splits: Path
    run_dir: Path
    n_samples: int
    pr_auc: float
    f1: float
    seconds: float


StageFn = Callable[[str, str], None]


def run_demo(workdir: Path, settings: DemoSettings | None = None,
             on_stage: StageFn | None = None) -> DemoResult:
    """Run every stage in ``workdir`` (recordings/, dataset/, dataset/splits/default/, run/)."""
    from paad_data.extraction.run import extract
    from paad_data.splitting.run import SplitRequest, split_dataset
    from paad_data.synth import synthesize

    settings = settings or DemoSettings()
    report = on_stage or (lambda _stage, _line: None)
    if workdir.exists() and any(workdir.iterdir()) and not (workdir / "recordings").is_dir():
        raise UsageError(f"{workdir}: folder exists and is not a paad-data demo folder; "
                         "pick an empty or new folder")
    started = time.perf_counter()
    recordings_dir = workdir / "recordings"
    dataset = workdir / names.DEFAULT_DATASET_DIR
    run_dir = workdir / "run"

    t0 = time.perf_counter()
    recordings = synthesize(
        recordings_dir, days=settings.days, recordings_per_day=settings.recordings_per_day,
        minutes=settings.minutes, fmt=settings.fmt, seed=settings.seed,
    )
    report("synth", f"{len(recordings)} recording(s), {settings.days} day(s) x "
           f"{settings.minutes:g} min ({settings.fmt}) in {time.perf_counter() - t0:.1f} s "
           f"-> {recordings_dir}")

    t0 = time.perf_counter()
    results = extract(recordings, dataset)
    n_samples = sum(r.n_samples for r in results)
    report("extract", f"{n_samples} samples from {len(results)} recording(s) in "
           f"{time.perf_counter() - t0:.1f} s -> {dataset}")

    t0 = time.perf_counter()
    split = split_dataset(dataset, SplitRequest(test_count=settings.test_count))
    summary = next(iter(split.summaries.values()), {})
    report("split", f"{_split_line(summary)} in {time.perf_counter() - t0:.1f} s "
           f"-> {split.folder}")

    t0 = time.perf_counter()
    trained = _train(dataset, split.folder, run_dir, settings)
    report("train", f"{settings.epochs} epoch(s) of the tiny CPU architecture (--arch tiny "
           "--recipe scratch, not the paper's ResNet-18, to stay fast), best test PR-AUC "
           f"{trained.best_pr_auc:.3f} (F1 {trained.best_f1:.3f}) at epoch "
           f"{trained.best_epoch} in {time.perf_counter() - t0:.1f} s -> {run_dir}")

    t0 = time.perf_counter()
    scores = _evaluate(trained.best, split.folder / f"{names.SPLIT_TEST}.parquet", dataset)
    report("evaluate", f"test PR-AUC {scores.overall.pr_auc:.3f}, F1 {scores.overall.f1:.3f} "
           f"over every (datapoint, step) in {time.perf_counter() - t0:.1f} s -> "
           f"{scores.out_dir}")
    return DemoResult(
        workdir=workdir, recordings=recordings_dir, dataset=dataset, splits=split.folder,
        run_dir=run_dir, n_samples=n_samples, pr_auc=scores.overall.pr_auc,
        f1=scores.overall.f1, seconds=time.perf_counter() - started,
    )


def _split_line(summary: dict[str, Any]) -> str:
    parts = []
    for name, entry in summary.get("splits", {}).items():
        after = entry.get("after", {})
        parts.append(f"{name}: {len(entry.get('days', []))} day(s), "
                     f"{after.get('datapoints', '?')} datapoints "
                     f"({after.get('anomalous', '?')} anomalous)")
    return "; ".join(parts) or "split written"


def _train(dataset: Path, split_dir: Path, run_dir: Path, settings: DemoSettings) -> TrainResult:
    from paad_data.model.network import ModelConfig
    from paad_data.model.train import train
    from paad_data.model.train_config import TrainConfig

    # The tiny architecture keeps the demo fast on a CPU; the paper's network is the
    # default of ``paad-data train`` (--arch paad --recipe paper).
    config = TrainConfig.from_recipe("scratch", dataset=dataset, split=split_dir,
                                     model=ModelConfig(arch="tiny"), epochs=settings.epochs,
                                     device="cpu", seed=settings.seed)
    return train(config, run_dir)


def _evaluate(checkpoint: Path, split_file: Path, dataset: Path) -> EvalResult:
    from paad_data.model.evaluate import evaluate

    return evaluate(checkpoint, split_file, dataset=dataset, device="cpu")
