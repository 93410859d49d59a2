"""Fixtures: synthetic 10 s recordings (written once per session); the in-process CLI
(``cli``) is tests/conftest.py's."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import NamedTuple

import pytest

from paad_data.synth import Knobs, write_recording
from tests.conftest import Cli, CliResult  # noqa: F401 - the fault tests import them here


class Synthetic(NamedTuple):
    bag: Path
    mcap: Path  # standalone MCAP, ros1 profile
    mcap_cdr: Path  # standalone MCAP, ros2 profile
    ros2: Path  # ROS2 bag folder, sqlite3


def write_synthetic(root: Path, seed: int, fmt: str, name: str, seconds: float = 10.0) -> Path:
    return write_recording(root / name, fmt=fmt, seed=seed, minutes=seconds / 60,
                           knobs=Knobs(draft_camera=True))


@pytest.fixture(scope="session")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> Synthetic:
    root = tmp_path_factory.mktemp("synthetic")
    return Synthetic(
        write_synthetic(root, 5, "bag", "field.bag"),
        write_synthetic(root, 5, "mcap", "field.mcap"),
        write_synthetic(root, 5, "mcap-cdr", "field-cdr.mcap"),
        write_synthetic(root, 5, "ros2", "field_ros2"),
    )


def extract_command(recordings: list[Path], dataset: Path, *extra: str) -> list[str]:
    """``python -m paad_data extract REC... -o DATASET --workers 1``, as a user runs it."""
    return [sys.executable, "-m", "paad_data", "extract", *map(str, recordings), "-o",
            str(dataset), "--workers", "1", *extra]


class Reference(NamedTuple):
    """Three recordings and their uninterrupted extraction (by a real process)."""

    recordings: list[Path]
    dataset: Path
    duration_s: float


@pytest.fixture(scope="session")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Reference:
    import subprocess
    import time

    root = tmp_path_factory.mktemp("three")
    recs = [write_synthetic(root, 20 + k, "bag", f"rec{k + 1}.bag") for k in range(3)]
    dataset = root / "reference"
    started = time.perf_counter()
    proc = subprocess.run(extract_command(recs, dataset), capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    return Reference(recs, dataset, time.perf_counter() - started)
