"""Per-step latency of the detector at batch 1 on this CPU, torch against onnxruntime.

For each architecture given (``--trunks``, ModelConfig's ``arch``: by default ``tiny`` and
``paad``, the authors' ResNet-18 network): an
untrained PAAD, its ONNX export, and the same inputs (real synthetic samples: camera
image, path image, LiDAR) given one step at a time, interleaved so that both runtimes see
the same machine load:

- model: ``paad_data.model.checkpoint.predict`` (torch, normalisation included) against
  ``OnnxModel`` (onnxruntime, normalisation inside the graph), one thread each;
- whole step: ``OnboardDetector.push`` of the message that makes a step final: reading the
  message, building the step's inputs with the sample stage (JPEG decode, path image),
  onnxruntime and the alarm rule.

Prints p50, p99 and max in ms per step against the 100 ms budget of a 10 Hz loop.

Usage: python benchmarks/deploy_latency.py [--steps 300] [--work DIR] [--trunks tiny,paad]
    [--threads 1,2]
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from paad_data import names
from paad_data.deploy.export import export_model
from paad_data.deploy.onboard import OnboardDetector
from paad_data.deploy.runtime import OnnxModel
from paad_data.extraction.run import extract
from paad_data.model.checkpoint import load_checkpoint, predict, save_checkpoint
from paad_data.model.network import PAAD, ModelConfig
from paad_data.model.train_config import TrainConfig
from paad_data.recording import open_recording
from paad_data.store.frames import decode_frames
from paad_data.store.layout import open_shard
from paad_data.synth import Knobs, write_recording


def _samples(work: Path) -> tuple[Path, Path, dict[str, np.ndarray]]:
    rec = work / "rec.bag"
    if not rec.exists():
        write_recording(rec, fmt="bag", seed=2, minutes=0.5, knobs=Knobs(failure_every_s=8.0))
    dataset = work / "dataset"
    if not dataset.exists():
        extract([rec], dataset)
    shard = next(p.name for p in (dataset / "shards").iterdir())
    group = open_shard(dataset, shard.removesuffix(names.SHARD_SUFFIX))
    arrays = {k: np.asarray(group[k][:]) for k in (names.ARR_PATH_IMAGE, names.ARR_LIDAR)}
    arrays[names.ARR_IMAGE] = decode_frames(group[names.ARR_IMAGE][:])
    return rec, dataset, arrays


def _stats(ms: list[float]) -> str:
    a = np.asarray(ms)
    return (f"p50 {np.percentile(a, 50):7.2f}  p99 {np.percentile(a, 99):7.2f}  "
            f"max {a.max():7.2f}  (n={len(a)})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--work", type=Path, default=None)
    parser.add_argument("--trunks", default="tiny,paad")
    parser.add_argument("--threads", default="1,2", help="CPU threads of both runtimes")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="deploy-latency-"))
    work.mkdir(parents=True, exist_ok=True)
    rec, dataset, arrays = _samples(work)
    n = len(arrays[names.ARR_LIDAR])
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch "
          f"{torch.__version__}; {n} samples of {rec.name}; batch 1")
    field = "arch"
    for trunk, threads in itertools.product(args.trunks.split(","),
                                            [int(t) for t in args.threads.split(",")]):
        torch.set_num_threads(threads)
        torch.manual_seed(0)
        config = TrainConfig(dataset=dataset, split=dataset, model=ModelConfig(**{field: trunk}))
        run = work / trunk
        run.mkdir(exist_ok=True)
        checkpoint = save_checkpoint(run / "best.pt", PAAD(config.model), config, epoch=0,
                                     metrics={})
        onnx_path = export_model(checkpoint, run / "paad.onnx").model_file
        model, _ = load_checkpoint(checkpoint)
        onnx = OnnxModel(onnx_path, threads=threads)
        times: dict[str, list[float]] = {"torch": [], "onnxruntime": []}
        runners = (("torch", lambda b, m=model: predict(m, b)), ("onnxruntime", onnx))
        for k in range(args.steps + 10):
            i = k % n
            batch = {key: v[i:i + 1] for key, v in arrays.items()}
            for name, fn in runners:
                started = time.perf_counter()
                fn(batch)
                if k >= 10:  # warm-up excluded
                    times[name].append(1000.0 * (time.perf_counter() - started))
        for name, ms in times.items():
            print(f"{trunk:9s} {threads} thr  model       {name:12s} {_stats(ms)}")
        step_ms = _whole_steps(rec, onnx_path, args.steps, threads)
        print(f"{trunk:9s} {threads} thr  whole step  onnxruntime  {_stats(step_ms)}")


def _whole_steps(rec: Path, model: Path, limit: int, threads: int) -> list[float]:
    """Milliseconds of each push that made a scored step final (the node's work for it)."""
    out: list[float] = []
    with open_recording(rec) as r:
        node = OnboardDetector(model, threads=threads)
        messages: list[Any] = [(raw.topic, raw.log_time_ns, bytes(raw.data))
                               for raw in r.raw_messages(list(node.subscriptions))]
    for topic, ns, data in messages:
        started = time.perf_counter()
        steps = node.push(topic, ns, data)
        spent = 1000.0 * (time.perf_counter() - started)
        if any(s.scored for s in steps):
            out.append(spent)
            if len(out) >= limit:
                break
    return out[5:]


if __name__ == "__main__":
    main()
