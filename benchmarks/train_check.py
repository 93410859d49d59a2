"""Issue 6's learning check: does PAAD learn the synthetic field, and only from real labels?

Synthesises 7 days (5 train / 2 test by day), extracts, splits with paad balance, trains on
the CPU (default: the paper's architecture and recipe, ``--arch paad --recipe paper``; the
trunk and ``conv`` start from random weights and stay frozen unless ``--unfreeze``; ``--arch
tiny`` for the small CPU variant); then the control, the same run with the training labels
shuffled:
a copy of the dataset (hard links, except the labels) whose label rows are permuted across
every sample of the training days, split again with paad balance (so the balancing picks
its rows by the shuffled labels, as it would from a dataset without signal) and trained the
same way. The test days keep their true labels. Shuffling after the balancing would not be
a null: the balanced rows were chosen with the true labels (every anomaly and its mirror,
every k-th normal), so the choice of rows carries label information by itself.
Prints the base rates (per step, and of a scorer that knows only the step index: labels
are monotone in the horizon, so later steps are more often failures), PR-AUC, F1, times.

    python benchmarks/train_check.py --work /tmp/train-check               # paper, 50 epochs
    python benchmarks/train_check.py --work /tmp/train-check --arch tiny --epochs 12
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from paad_data.extraction.run import extract
from paad_data.model.metrics import average_precision
from paad_data.model.network import ModelConfig
from paad_data.model.train import train
from paad_data.model.train_config import RECIPES, TrainConfig, default_recipe
from paad_data.splitting.run import SplitRequest, split_dataset
from paad_data.synth import synthesize


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--work", type=Path, default=Path("/tmp/train-check"))
    parser.add_argument("--days", type=int, default=7)
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--arch", default="paad", choices=("paad", "resnet18-1x1", "tiny"))
    parser.add_argument("--recipe", default=None, choices=tuple(RECIPES),
                        help="default: paper for paad, scratch for the variants")
    parser.add_argument("--unfreeze", action="store_true", help="train the trunk and conv too")
    parser.add_argument("--epochs", type=int, default=None, help="default: the recipe's")
    parser.add_argument("--no-control", action="store_true", help="skip the shuffled run")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    recipe = args.recipe or default_recipe(args.arch)

    rec = args.work / "recordings"
    dataset = args.work / "dataset"
    if not rec.is_dir():
        t0 = time.perf_counter()
        synthesize(rec, days=args.days, recordings_per_day=1, minutes=args.minutes,
                   fmt="bag", seed=args.seed)
        print(f"synth: {time.perf_counter() - t0:.0f} s")
    if not (dataset / "index.parquet").is_file():
        t0 = time.perf_counter()
        extract(sorted(rec.glob("*.bag")), dataset, workers=1)
        print(f"extract: {time.perf_counter() - t0:.0f} s")
    split = split_dataset(dataset, SplitRequest(test_count=2))
    test = pq.read_table(split.folder / "test.parquet")
    labels = np.stack(pq.read_table(dataset / "index.parquet").column("anomalous").to_numpy())
    test_anom = test.column("anomalous").to_numpy()
    print(f"datapoints: {len(labels)}, anomalous {labels.mean():.3f}; "
          f"test {len(test_anom)}, anomalous {test_anom.mean():.3f}")

    test_days = sorted(set(test.column("day").to_pylist()))
    runs = [("real", dataset, split.folder)]
    if not args.no_control:
        shuffled = shuffled_dataset(dataset, args.work / "dataset-shuffled", test_days,
                                    args.seed)
        control = split_dataset(shuffled, SplitRequest(test_days=tuple(test_days)))
        control_test = pq.read_table(control.folder / "test.parquet")
        assert control_test.column("anomalous").to_pylist() == test_anom.tolist(), \
            "the control's test split must keep the true labels"
        runs.append(("shuffled", shuffled, control.folder))
    results: dict[str, dict[str, object]] = {}
    for name, data, folder in runs:
        config = TrainConfig.from_recipe(recipe, dataset=data, split=folder,
                                         model=ModelConfig(arch=args.arch), device="cpu",
                                         seed=args.seed)
        if args.unfreeze:
            config = dataclasses.replace(config, model=dataclasses.replace(
                config.model, freeze_backbone=False))
        if args.epochs is not None:
            config = dataclasses.replace(config, epochs=args.epochs)
        epochs = config.epochs
        t0 = time.perf_counter()
        result = train(config, args.work / f"run-{name}")
        seconds = time.perf_counter() - t0
        last = result.history[-1]
        results[name] = {"best_pr_auc": result.best_pr_auc, "best_f1": result.best_f1,
                         "best_epoch": result.best_epoch, "last_pr_auc": last.pr_auc,
                         "seconds": round(seconds, 1)}
        per_epoch = [round(r.pr_auc, 4) for r in result.history]
        results[name]["pr_auc_by_epoch"] = per_epoch
        frozen = "frozen" if config.model.freeze_backbone else "unfrozen"
        print(f"{name} ({args.arch}, recipe {recipe}, alpha {result.config.alpha:g}, "
              f"{frozen}): best PR-AUC {result.best_pr_auc:.4f} (F1 {result.best_f1:.4f}) at "
              f"epoch {result.best_epoch}/{epochs}, last {last.pr_auc:.4f}, "
              f"{seconds:.0f} s")
    step_rate, prior_ap = _base_rates(dataset, split.folder / "test.parquet")
    print(json.dumps({"test_step_base_rate": step_rate, "step_index_prior_pr_auc": prior_ap,
                      **results}, indent=1))


def shuffled_dataset(dataset: Path, out: Path, test_days: list[str], seed: int) -> Path:
    """A copy of ``dataset`` whose label rows are permuted across the samples of every day
    not in ``test_days``; the other arrays are hard links to the original's files."""
    import zarr

    from paad_data.store.index import write_index

    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(dataset, out, copy_function=os.link,
                    ignore=shutil.ignore_patterns("splits"))
    index = pq.read_table(dataset / "index.parquet")
    train_shards = sorted({s for s, d in zip(index.column("shard").to_pylist(),
                                             index.column("day").to_pylist(), strict=True)
                           if d not in test_days})
    groups = {s: zarr.open_group(str(dataset / "shards" / f"{s}.zarr"), mode="r")
              for s in train_shards}
    labels = [np.asarray(g["label"][:]) for g in groups.values()]
    pooled = np.concatenate(labels)
    pooled = pooled[np.random.default_rng([seed, 11]).permutation(len(pooled))]
    start = 0
    for shard, original in zip(train_shards, labels, strict=True):
        target = out / "shards" / f"{shard}.zarr"
        shutil.rmtree(target / "label" / "c")  # the hard links: never write through them
        group = zarr.open_group(str(target), mode="a")
        # Every chunk written, as the shard writer writes them: zarr leaves out chunks of
        # fill values by default, which paad-data's readers refuse as missing.
        with zarr.config.set({"array.write_empty_chunks": True}):
            group["label"][:] = pooled[start : start + len(original)]
        start += len(original)
    (out / "index.parquet").unlink()
    (out / "dataset.json").unlink()
    write_index(out)
    return out


def _base_rates(dataset: Path, split_file: Path) -> tuple[float, float]:
    """The fraction of positive (datapoint, step) pairs (a random scorer's PR-AUC), and the
    PR-AUC of a scorer that knows only the step index."""
    import zarr

    rows = pq.read_table(split_file).to_pydict()
    labels = []
    for shard in sorted(set(rows["shard"])):
        label = zarr.open_group(str(dataset / "shards" / f"{shard}.zarr"), mode="r")["label"][:]
        picks = [r for s, r in zip(rows["shard"], rows["row"], strict=True) if s == shard]
        labels.append(label[picks])
    label = np.concatenate(labels)
    step = np.broadcast_to(np.arange(label.shape[1], dtype=np.float64), label.shape)
    tie_break = np.random.default_rng(0).random(label.shape) * 1e-6
    return float(label.mean()), average_precision(label.ravel(), (step + tie_break).ravel())


if __name__ == "__main__":
    main()
