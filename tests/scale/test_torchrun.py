"""`paad-data train` under torchrun: 2 processes with gloo on the CPU train one epoch of
the tiny model; rank 0 alone writes the run folder, and its PR-AUC is the whole test split's.

Each rank also reads its own half of the training chunks (checked in-process below)."""

from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from paad_data import names
from paad_data.model.checkpoint import load_checkpoint
from paad_data.model.chunks import fields_for
from paad_data.model.distributed import Ranks
from paad_data.model.evaluate import predict_rows
from paad_data.model.metrics import average_precision
from paad_data.model.stream import KEY_INDEX, ChunkStream
from paad_data.splitting import SplitRequest, split_dataset
from paad_data.store.splits import read_split

RUN_FILES = ["best.pt", "config.json", "last.pt", "learning_curve.png", "metrics.csv"]


@pytest.fixture(scope="module")
def split(local_dataset, tmp_path_factory) -> Path:
    """A day split of the local executor's dataset, kept outside the dataset folder."""
    result = split_dataset(local_dataset, SplitRequest(
        splits_dir=tmp_path_factory.mktemp("splits")))
    return result.folder


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_two_gloo_ranks_train_one_epoch_and_write_one_run(local_dataset, split,
                                                          tmp_path) -> None:
    run = tmp_path / "runs" / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2",
           "--master-addr", "127.0.0.1", "--master-port", str(free_port()),
           "-m", "paad_data", "train", "--arch", "tiny", "--dataset", str(local_dataset),
           "--split", str(split),
           "--epochs", "1", "--device", "cpu", "--workers", "0", "-o", str(run)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env,
                          check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "rank 0 of 2 (gloo on cpu)" in done.stderr
    assert "rank 1 of 2 (gloo on cpu)" in done.stderr
    # Rank 0 alone prints: the line on the architecture and recipe, the summary.
    assert done.stderr.count("paad-data: arch tiny, recipe scratch") == 1
    assert done.stdout.count("best test PR-AUC") == 1, done.stdout
    assert sorted(p.name for p in run.iterdir()) == RUN_FILES
    assert [p.name for p in run.parent.iterdir()] == ["run"]
    with (run / "metrics.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert row["epoch"] == "1" and row["eval_split"] == "test"
    assert np.isfinite(float(row["pr_auc"]))
    # The gathered PR-AUC is that of the saved model over the whole test split.
    model, _ = load_checkpoint(run / "last.pt")
    rows = read_split(local_dataset, split / f"{names.SPLIT_TEST}.parquet")
    assert rows.label.any()  # positives in the test split: the PR-AUC means something
    stream = ChunkStream(local_dataset, rows, fields_for(model.config.modalities,
                                                         model.config.path_view),
                         batch_size=64, shuffle=False)
    probs = predict_rows(model, stream, torch.device("cpu"))
    assert float(row["pr_auc"]) == pytest.approx(average_precision(rows.label, probs),
                                                 abs=1e-4)


def test_each_rank_reads_its_own_chunks_and_together_all(local_dataset, split) -> None:
    rows = read_split(local_dataset, split / f"{names.SPLIT_TRAIN}.parquet")
    fields = (names.ARR_PATH_IMAGE, names.ARR_LIDAR)
    seen = []
    for rank in range(2):
        stream = ChunkStream(local_dataset, rows, fields, batch_size=4, shuffle=True, seed=3,
                             start_epoch=1, ranks=Ranks(rank, 2))
        seen.append(np.concatenate([b[KEY_INDEX].numpy() for b in stream]))
    assert len(seen[0]) and len(seen[1])
    assert not set(seen[0].tolist()) & set(seen[1].tolist())
    assert sorted(np.concatenate(seen).tolist()) == list(range(len(rows)))
