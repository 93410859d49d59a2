"""Short synthetic recordings in every format, written once per session."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from synth_support import DAY, KNOBS, MINUTES, SEED

from paad_data.synth import FORMATS, write_recording


@pytest.fixture(scope="session")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One 24 s recording per format, all from the same seed, day and knobs."""
    root = tmp_path_factory.mktemp("synth")
    names = {"bag": "r.bag", "ros2": "r2", "ros2-mcap": "r2m", "mcap": "r.mcap",
             "mcap-cdr": "rc.mcap"}
    return {
        fmt: write_recording(root / fmt / names[fmt], fmt=fmt, seed=SEED, minutes=MINUTES,
                             day_index=DAY, knobs=KNOBS)
        for fmt in FORMATS
    }
