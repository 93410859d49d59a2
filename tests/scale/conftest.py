"""Fixtures: six synthetic ROS1 bags over two days, and their dataset from the local
executor, which every scale-out run must reproduce exactly."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # killer.py, for the Dask worker plugin

from paad_data.extraction.run import extract  # noqa: E402
from paad_data.synth import synthesize  # noqa: E402


@pytest.fixture(scope="session")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("recordings")
    # seed 1 gives failures on both days, so both splits hold anomalies
    return synthesize(out, days=2, recordings_per_day=3, minutes=0.3, fmt="bag", seed=1)


@pytest.fixture(scope="session")
def local_dataset(recordings: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    dataset = tmp_path_factory.mktemp("local") / "ds"
    extract(recordings, dataset, workers=1)
    return dataset
