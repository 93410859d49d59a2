"""Time a ResNet-18 PAAD training epoch on the GPU and print samples/s.

Without a CUDA GPU it says so and exits 0. Without --dataset it writes a synthetic dataset
(benchmarks/loader_bench.py's writer) to a temporary folder first.

Usage: python scripts/gpu_epoch.py [--dataset DATASET --split SPLITS_DIR] [--samples 4000]
       [--epochs 2] [--workers N] [--batch-size 16] [--freeze-backbone]
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from paad_data import names
from paad_data.model.network import ModelConfig
from paad_data.model.train import train
from paad_data.model.train_config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]


def _synthetic(folder: Path, samples: int) -> tuple[Path, Path]:
    spec = importlib.util.spec_from_file_location("loader_bench",
                                                  ROOT / "benchmarks" / "loader_bench.py")
    if spec is None or spec.loader is None:
        raise SystemExit("gpu_epoch: benchmarks/loader_bench.py is missing")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    dataset = folder / "dataset"
    train_file = bench.write_dataset(dataset, samples, 4, np.random.default_rng(0))
    # Score after each epoch on a small part of the data (the timing is the train pass).
    shutil.copy(train_file, train_file.with_name(f"{names.SPLIT_TEST}.parquet"))
    return dataset, train_file.parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path)
    parser.add_argument("--split", type=Path)
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--workers", type=int)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--freeze-backbone", action="store_true")
    args = parser.parse_args()
    if not torch.cuda.is_available():
        print("gpu_epoch: no CUDA GPU is visible to torch here; nothing to time")
        return 0
    print(f"gpu_epoch: {torch.cuda.get_device_name(0)}, torch {torch.__version__}")
    tmp = Path(tempfile.mkdtemp(prefix="paad-gpu-epoch-"))
    try:
        if args.dataset is None:
            started = time.perf_counter()
            dataset, split = _synthetic(tmp, args.samples)
            seconds = time.perf_counter() - started
            print(f"wrote {args.samples} synthetic samples in {seconds:.0f} s")
        else:
            dataset = args.dataset
            split = args.split or dataset / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME
        config = TrainConfig(
            dataset=dataset, split=split, device="cuda", epochs=args.epochs,
            model=ModelConfig(arch="paad", freeze_backbone=args.freeze_backbone),
            batch_size=args.batch_size, workers=args.workers,
        )
        result = train(config, tmp / "run")
        for r in result.history:
            print(f"epoch {r.epoch}: {r.samples_per_s:,.0f} samples/s "
                  f"({r.train_s:.1f} s train pass), loss {r.loss:.3f}")
        print(f"gpu_epoch: resnet18, batch {args.batch_size}: "
              f"{result.history[-1].samples_per_s:,.0f} samples/s (last epoch)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
