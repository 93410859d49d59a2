"""Validate-test fixtures: the split tests' synthetic dataset builder (tests/split)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "split"))

from split_synthetic import SynthDataset, build_dataset


@pytest.fixture
def small_dataset(tmp_path: Path) -> SynthDataset:
    """Three days, 1-2 recordings each, 12 samples per recording, writable by the test."""
    return build_dataset(tmp_path / "dataset", days=("2021-06-01", "2021-06-02", "2021-06-03"),
                         samples=12, chunk=5, failure_rate=0.08, seed=2)
