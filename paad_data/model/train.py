"""Training PAAD: epochs over the training split, scored after each on the test split (or
val, where the split has one), with metrics.csv, best.pt, last.pt, config.json and the
learning curve written to the run folder as it goes; ``resume`` continues a run."""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from paad_data import names
from paad_data.errors import TrainingError
from paad_data.model import distributed
from paad_data.model.augment import Jitter
from paad_data.model.checkpoint import init_weights, read_checkpoint, save_checkpoint
from paad_data.model.chunks import fields_for
from paad_data.model.device import place
from paad_data.model.evaluate import predict_rows
from paad_data.model.feed import Feed, epoch_seed, make_feed
from paad_data.model.loader import ThreadLoader
from paad_data.model.loss import paad_loss, reference_alpha
from paad_data.model.metrics import average_precision, f1_at
from paad_data.model.network import PAAD
from paad_data.model.resnet import ResNet18, load_backbone_weights
from paad_data.model.stream import KEY_WEIGHT, ChunkStream
from paad_data.model.train_config import TrainConfig
from paad_data.store.splits import SplitRows, read_split, warn_if_stale
from paad_data.viz.figures import learning_curve
from paad_data.viz.plot import with_format

log = logging.getLogger(__name__)
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.csv"
BEST_FILE = "best.pt"
LAST_FILE = "last.pt"
CURVE_FILE = "learning_curve.png"


@dataclass(frozen=True)
class EpochRecord:
    """One line of metrics.csv (epochs count from 1)."""

    epoch: int
    loss: float
    bce: float
    recon: float
    kl: float
    eval_split: str
    pr_auc: float
    f1: float
    train_s: float
    samples_per_s: float


@dataclass(frozen=True)
class TrainResult:
    run_dir: Path
    config: TrainConfig
    history: list[EpochRecord]
    best_epoch: int
    best_pr_auc: float
    best_f1: float
    best: Path
    last: Path
    metrics: Path
    curve: Path


class Progress(Protocol):
    """What the CLI shows: a bar per phase of each epoch, and each epoch's scores."""

    def start(self, phase: str, epoch: int, total: int) -> None: ...
    def advance(self, n: int) -> None: ...
    def epoch_done(self, record: EpochRecord) -> None: ...


class _Quiet:
    def start(self, phase: str, epoch: int, total: int) -> None:
        pass

    def advance(self, n: int) -> None:
        pass

    def epoch_done(self, record: EpochRecord) -> None:
        pass


def default_run_dir(root: Path = Path("runs")) -> Path:
    return root / datetime.now().strftime("%Y%m%d-%H%M%S")


def resume_config(run_dir: Path, epochs: int | None = None) -> TrainConfig:
    """The config of the run in ``run_dir`` (from last.pt), with ``epochs`` raised if given.
    TrainingError where no epoch would be left to train (``epochs`` at or below those done,
    or, without it, the run complete)."""
    state = read_checkpoint(run_dir / LAST_FILE)
    config = _config_from(state)
    done = len(state.get("history", []))
    if epochs is not None and epochs <= done:
        raise TrainingError(f"{run_dir}: {done} epoch(s) already trained; --epochs {epochs} "
                            f"leaves none to resume: give more than {done}")
    if epochs is None and config.epochs <= done:
        raise TrainingError(f"{run_dir}: the run is complete ({done} of {config.epochs} "
                            f"epochs); give --epochs above {done} to train on")
    return dataclasses.replace(config, epochs=epochs) if epochs is not None else config


def _config_from(state: dict[str, Any]) -> TrainConfig:
    return TrainConfig.from_dict(state["config"])


def train(config: TrainConfig, run_dir: Path, progress: Progress | None = None,
          *, resume: bool = False, figure_format: str = "png") -> TrainResult:
    """Train (or, with ``resume``, continue) the run in ``run_dir``; see the module doc."""
    trunk = "tiny" if config.model.arch == "tiny" else "resnet18"  # named: no note from place
    ranks, device = distributed.start(place(config.device, trunk).device)
    try:
        return _train(config, run_dir, progress if ranks.is_main else None, resume=resume,
                      ranks=ranks, device=device, figure_format=figure_format)
    finally:
        distributed.stop(ranks)


def _train(config: TrainConfig, run_dir: Path, progress: Progress | None, *, resume: bool,
           ranks: distributed.Ranks, device: torch.device, figure_format: str) -> TrainResult:
    train_rows, eval_name, eval_rows = _read_rows(config)
    if config.alpha is None:  # the reference's 0.01 x batches per training epoch
        config = dataclasses.replace(
            config, alpha=reference_alpha(len(train_rows), config.batch_size))
    model, optimizer = _build(config, device)
    run = _Run(config, run_dir, progress or _Quiet(), device, model, optimizer, eval_name,
               eval_rows, ranks=ranks, stepper=distributed.wrap(model, ranks, device),
               curve_file=with_format(Path(CURVE_FILE), figure_format).name)
    if ranks.is_main:
        run_dir.mkdir(parents=True, exist_ok=True)
    if resume:
        state = read_checkpoint(run_dir / LAST_FILE)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        run.history = [EpochRecord(**r) for r in state["history"]]
        best = float(state["best"][0])  # -1.0: undefined, in runs saved before NaN was kept
        run.best = (math.nan if best == -1.0 else best, int(state["best"][1]),
                    float(state["best"][2]))
    elif ranks.is_main:
        _write_text(run_dir / CONFIG_FILE, json.dumps(config.to_dict(), indent=2))

    fields = fields_for(config.model.modalities, config.model.path_view)
    jitter = Jitter() if config.jitter and "camera" in config.model.modalities else None
    feed = make_feed(config.dataset, train_rows, fields, batch_size=config.batch_size,
                     seed=config.seed, device=device, workers=config.workers, jitter=jitter,
                     kind=config.loader, order=config.shuffle, cache_mb=config.cache_mb,
                     buffer_samples=config.buffer_samples, start_epoch=len(run.history),
                     ranks=ranks)
    run.eval_stream, run.eval_positions = distributed.eval_share(
        config.dataset, eval_rows, fields, batch_size=64, ranks=ranks)
    workers = feed.loader.workers if isinstance(feed.loader, ThreadLoader) \
        else feed.loader.num_workers
    threads = torch.get_num_threads()
    if device.type == "cpu":
        # The workers have cores of their own: more threads here than cores left makes
        # torch's thread pool spin against them (10x slower steps were measured).
        torch.set_num_threads(max(1, distributed.cores_per_rank() - workers))
    log.info("training on %s (arch %s, recipe %s, alpha %g on the %s of the step BCEs, "
             "%d loader %s, %d torch threads): %d train rows, %d %s rows", device,
             config.model.arch, config.recipe, config.alpha, config.bce_reduction, workers,
             "threads" if isinstance(feed.loader, ThreadLoader) else "processes",
             torch.get_num_threads(), len(train_rows),
             len(eval_rows), eval_name)
    try:
        for epoch in range(len(run.history) + 1, config.epochs + 1):
            run.epoch(epoch, feed, len(train_rows))
    finally:
        torch.set_num_threads(threads)
        del feed  # shuts the workers down
    if not run.history:
        raise TrainingError(f"{run_dir}: no epoch to run (--epochs {config.epochs})")
    best_score, best_epoch, best_f1 = run.best
    return TrainResult(run_dir, config, run.history, best_epoch, best_score, best_f1,
                       run_dir / BEST_FILE, run_dir / LAST_FILE, run_dir / METRICS_FILE,
                       run_dir / run.curve_file)


def _rank(pr_auc: float) -> float:
    """Where a PR-AUC ranks: itself, an undefined one (NaN; -1.0 in runs saved before
    this) -1, none yet -inf."""
    return pr_auc if math.isfinite(pr_auc) or pr_auc == -math.inf else -1.0


@dataclass
class _Run:
    """The state of a training run between epochs."""

    config: TrainConfig
    run_dir: Path
    shown: Progress
    device: torch.device
    model: PAAD
    optimizer: torch.optim.Adam
    eval_name: str
    eval_rows: SplitRows
    eval_stream: ChunkStream | None = None
    ranks: distributed.Ranks = field(default_factory=distributed.Ranks)
    stepper: torch.nn.Module | None = None  # the model, or its DDP wrapper under torchrun
    eval_positions: np.ndarray | None = None  # this rank's eval rows, under torchrun
    history: list[EpochRecord] = field(default_factory=list)
    best: tuple[float, int, float] = (-math.inf, 0, math.nan)  # (PR-AUC, epoch, F1)
    curve_file: str = CURVE_FILE  # learning_curve.png, .pdf or .svg

    def epoch(self, epoch: int, feed: Feed, n_train: int) -> None:
        """Train one epoch, score the eval split, write checkpoints, metrics and the curve."""
        assert self.eval_stream is not None
        config, run_dir = self.config, self.run_dir
        self.shown.start("train", epoch, n_train)
        loss, bce, recon, kl, train_s, seen = _train_epoch(
            self.stepper or self.model, self.optimizer, feed, config, device=self.device,
            epoch=epoch, shown=self.shown, ranks=self.ranks)
        self.shown.start(self.eval_name, epoch, len(self.eval_rows))
        probs = predict_rows(self.model, self.eval_stream, self.device)  # float32
        if self.eval_positions is not None:  # every rank scored its share: the whole split
            probs = distributed.gather_rows(probs, self.eval_positions, len(self.eval_rows),
                                            self.ranks)
        self.shown.advance(len(self.eval_rows))
        labels = self.eval_rows.label
        pr_auc, f1 = average_precision(labels, probs), f1_at(labels, probs)
        record = EpochRecord(epoch, loss, bce, recon, kl, self.eval_name, pr_auc, f1, train_s,
                             seen / train_s if train_s > 0 else math.nan)
        self.history.append(record)
        metrics = dataclasses.asdict(record)
        # An undefined PR-AUC (no failure among the eval rows) ranks below every defined
        # one and is kept as NaN: the first epoch is best until one scores.
        improved = _rank(pr_auc) > _rank(self.best[0])
        if improved:
            self.best = (pr_auc, epoch, f1)
        if self.ranks.is_main:  # under torchrun, the other ranks write nothing
            if improved:
                save_checkpoint(run_dir / BEST_FILE, self.model, config, epoch=epoch,
                                metrics=metrics)
            save_checkpoint(run_dir / LAST_FILE, self.model, config, epoch=epoch,
                            metrics=metrics,
                            extra={"optimizer": self.optimizer.state_dict(),
                                   "history": [dataclasses.asdict(r) for r in self.history],
                                   "best": list(self.best)})
            _write_metrics(run_dir / METRICS_FILE, self.history)
            _plot(run_dir / self.curve_file, self.history)
        self.shown.epoch_done(record)
        log.debug("epoch %d: loss %.4f, %s PR-AUC %.4f, F1 %.4f", epoch, loss, self.eval_name,
                  pr_auc, f1)


def _read_rows(config: TrainConfig) -> tuple[SplitRows, str, SplitRows]:
    """The training rows and the rows scored after each epoch: val where the split has it,
    else test (the reference keeps the checkpoint with the best test average precision)."""
    split = config.split
    warn_if_stale(config.dataset, split)  # recordings extracted after the split: left out
    train_rows = read_split(config.dataset, split / f"{names.SPLIT_TRAIN}.parquet")
    eval_name = names.SPLIT_VAL if (split / f"{names.SPLIT_VAL}.parquet").is_file() \
        else names.SPLIT_TEST
    eval_rows = read_split(config.dataset, split / f"{eval_name}.parquet")
    return train_rows, eval_name, eval_rows


def _build(config: TrainConfig, device: torch.device) -> tuple[PAAD, torch.optim.Adam]:
    """The seeded model (with its starting weights loaded) on ``device``, and its optimiser
    over the parameters that are not frozen."""
    torch.manual_seed(config.seed)
    model = PAAD(config.model)
    if config.backbone_weights is not None:
        if model.image_cnn is None or not isinstance(model.image_cnn.backbone, ResNet18):
            raise TrainingError(f"{config.backbone_weights}: backbone weights need a ResNet-18 "
                                "trunk (arch paad or resnet18-1x1) and the camera modality")
        load_backbone_weights(model.image_cnn.backbone, config.backbone_weights)
    if config.init_from is not None:
        what = init_weights(model, config.init_from)
        log.info("starting from %s (%s)", config.init_from, what)
    elif config.backbone_weights is None and model.fixed():
        log.warning("the frozen %s starts from random weights (neither --init-from nor "
                    "--backbone-weights given): a fixed random projection of the image. "
                    "The paper starts from the authors' row-following network (--init-from "
                    "FILE); or train it with --unfreeze (docs/training.md)",
                    "trunk and conv" if config.model.arch == "paad" else "trunk")
    model.to(device)
    if device.type == "cuda":
        model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    params = [p for p in model.parameters() if p.requires_grad]
    return model, torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)


def _train_epoch(
    model: torch.nn.Module, optimizer: torch.optim.Adam, feed: Feed, config: TrainConfig, *,
    device: torch.device, epoch: int, shown: Progress, ranks: distributed.Ranks | None = None,
) -> tuple[float, float, float, float, float, int]:
    """One pass over the loader: mean loss, BCE, reconstruction, KL, seconds, samples
    (over every rank under torchrun: ``model`` is then the DDP wrapper)."""
    # Dropout, sampling and jitter: fixed per epoch, and per rank under torchrun.
    torch.manual_seed(epoch_seed(config.seed, epoch, ranks))
    amp = device.type == "cuda" and config.amp  # mixed precision only when asked
    assert config.alpha is not None, "alpha is resolved before the first epoch"
    alpha = config.alpha
    model.train()
    sums = torch.zeros(4, device=device)
    seen = 0
    started = time.perf_counter()
    with distributed.uneven(model):
        for inputs, batch in feed.epoch(epoch):
            labels = batch[names.ARR_LABEL].to(device, non_blocking=True)
            weight = batch[KEY_WEIGHT].to(device, non_blocking=True)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
                out = model(inputs)
            parts = paad_loss(out, labels, weight, inputs.lidar, alpha,
                              bce_reduction=config.bce_reduction)
            optimizer.zero_grad(set_to_none=True)
            parts.total.backward()  # type: ignore[no-untyped-call]
            optimizer.step()
            n = len(labels)
            sums += torch.stack([p.detach() for p in parts]) * n
            seen += n
            shown.advance(n)
    seconds = time.perf_counter() - started
    totals = distributed.sum_across(torch.cat([sums, sums.new_tensor([seen])]),
                                    ranks or distributed.Ranks())
    sums, seen = totals[:4], round(float(totals[4]))
    loss, bce, recon, kl = (sums / max(seen, 1)).tolist()
    if not math.isfinite(loss):
        raise TrainingError(f"epoch {epoch}: the loss is {loss}; lower the learning rate or "
                            "alpha")
    return loss, bce, recon, kl, seconds, seen


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f"{names.TMP_PREFIX}{path.name}")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _write_metrics(path: Path, history: list[EpochRecord]) -> None:
    tmp = path.with_name(f"{names.TMP_PREFIX}{path.name}")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=[x.name for x in dataclasses.fields(EpochRecord)])
        writer.writeheader()
        writer.writerows(dataclasses.asdict(r) for r in history)
    tmp.replace(path)


def _plot(path: Path, history: list[EpochRecord]) -> None:
    learning_curve([r.epoch for r in history], [r.loss for r in history],
                   [r.pr_auc for r in history], path, eval_f1=[r.f1 for r in history],
                   eval_name=history[-1].eval_split)
