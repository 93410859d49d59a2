"""Split-test fixtures: a synthetic 7-day dataset in the shared format (split_synthetic.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from split_synthetic import SynthDataset, build_dataset


@pytest.fixture(scope="module")
def seven_days(tmp_path_factory: pytest.TempPathFactory) -> SynthDataset:
    """Seven days, 1-2 recordings a day, about 10 % anomalous datapoints; read-only."""
    return build_dataset(tmp_path_factory.mktemp("seven") / "dataset")


@pytest.fixture
def fresh_dataset(tmp_path: Path) -> SynthDataset:
    """The same kind of dataset, writable by the test."""
    return build_dataset(tmp_path / "dataset", samples=24)
