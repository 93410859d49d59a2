"""Synthetic recordings with faults at known times, extracted once per session."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import pytest

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.extraction.run import extract
from paad_data.store import layout
from paad_data.synth import Fault, Knobs, read_truth, write_recording

# One recording with four faults that do not touch each other's streams, one with a clock
# jump (every stream falls back to receive times after it), one without any.
FAULTS = (Fault("camera_freeze", 4.0, 9.5), Fault("lidar_blind", 11.0, 14.25),
          Fault("plan_stale", 16.0, 20.0), Fault("mode_flap", 23.0, 25.0))
JUMP = (Fault("clock_jump", 12.0, jump_s=5.0),)
KNOBS = Knobs(draft_camera=True, failures=False, occlusion_every_s=1e9)


class Extracted(NamedTuple):
    path: Path
    truth: dict[str, Any]
    attrs: dict[str, Any]
    dataset: Path


def _extract(root: Path, name: str, faults: tuple[Fault, ...],
             config: ExtractConfig | None = None) -> Extracted:
    rec = write_recording(root / f"{name}.bag", fmt="bag", seed=5, minutes=0.5, knobs=KNOBS,
                          faults=faults)
    dataset = root / f"ds-{name}"
    result = extract([rec], dataset, config or ExtractConfig(), workers=1)[0]
    return Extracted(rec, read_truth(rec), layout.shard_attrs(dataset, result.shard), dataset)


@pytest.fixture(scope="session")
def faulty(tmp_path_factory: pytest.TempPathFactory) -> Extracted:
    return _extract(tmp_path_factory.mktemp("health"), "faulty", FAULTS)


@pytest.fixture(scope="session")
def jumped(tmp_path_factory: pytest.TempPathFactory) -> Extracted:
    return _extract(tmp_path_factory.mktemp("health"), "jumped", JUMP)


@pytest.fixture(scope="session")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Extracted:
    return _extract(tmp_path_factory.mktemp("health"), "clean", ())


def health(x: Extracted) -> dict[str, Any]:
    found: dict[str, Any] = x.attrs[names.ATTR_HEALTH]
    return found
