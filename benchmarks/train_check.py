"""Issue 6's learning check: does PAAD learn the synthetic field, and only from real labels?

Synthesises 7 days (5 train / 2 test by day), extracts, splits with paad balance, trains the
tiny backbone on the CPU, then two controls with the training labels shuffled across rows:
- "shuffled": the same balanced split. Its rows were chosen with the true labels (every
  anomaly and its mirror, every k-th normal), so the selection itself carries label
  information, and this control can climb above the base rate;
- "shuffled-unbalanced": every training-day row (--balance none), so that neither the
  labels nor the choice of rows says anything: the clean null.
Prints the base rates (per step, and of a scorer that knows only the step index: labels
are monotone in the horizon, so later steps are more often failures), PR-AUC, F1, times.

    python benchmarks/train_check.py --work /tmp/train-check --epochs 12
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from paad_data.dataset.extract import extract
from paad_data.model.metrics import average_precision
from paad_data.model.network import ModelConfig
from paad_data.model.train import train
from paad_data.model.train_config import TrainConfig
from paad_data.split.balance import Balance
from paad_data.split.run import SplitRequest, split_dataset
from paad_data.synth import synthesize


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--work", type=Path, default=Path("/tmp/train-check"))
    parser.add_argument("--days", type=int, default=7)
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--epochs", type=int, default=12)
    parser.add_argument("--control-epochs", type=int, default=4,
                        help="epochs of the unbalanced control (4x the rows of the split)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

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

    unbalanced = split_dataset(dataset, SplitRequest(test_count=2, balance=Balance.NONE,
                                                     name="unbalanced"))
    results = {}
    runs = (("real", split.folder, False, args.epochs),
            ("shuffled", split.folder, True, args.epochs),
            ("shuffled-unbalanced", unbalanced.folder, True, args.control_epochs))
    for name, folder, shuffle, epochs in runs:
        config = TrainConfig(dataset=dataset, split=folder,
                             model=ModelConfig(backbone="tiny"), epochs=epochs,
                             device="cpu", seed=args.seed, shuffle_labels=shuffle)
        t0 = time.perf_counter()
        result = train(config, args.work / f"run-{name}")
        seconds = time.perf_counter() - t0
        last = result.history[-1]
        results[name] = {"best_pr_auc": result.best_pr_auc, "best_f1": result.best_f1,
                         "best_epoch": result.best_epoch, "last_pr_auc": last.pr_auc,
                         "seconds": round(seconds, 1)}
        print(f"{name}: best PR-AUC {result.best_pr_auc:.4f} (F1 {result.best_f1:.4f}) at "
              f"epoch {result.best_epoch}/{epochs}, last {last.pr_auc:.4f}, "
              f"{seconds:.0f} s")
    step_rate, prior_ap = _base_rates(dataset, split.folder / "test.parquet")
    print(json.dumps({"test_step_base_rate": step_rate, "step_index_prior_pr_auc": prior_ap,
                      **results}, indent=1))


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
