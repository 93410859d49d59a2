"""The replay tests' recording: 20 s, manual from 6 to 8 s and from 14 to 16 s, the
LiDAR's forward view blocked from 10.0 to 10.5 s and 80 % blocked from 11.0 to 11.5 s."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from replay_bags import FORWARD, PARTIAL_BEAMS, Spec, write_bag


@pytest.fixture(scope="session")
def known_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    spec = Spec(
        duration_s=20.0, manual=[(6.0, 8.0), (14.0, 16.0)],
        blocked=[(10.0, 10.5, FORWARD.stop - FORWARD.start), (11.0, 11.5, PARTIAL_BEAMS)],
    )
    return write_bag(tmp_path_factory.mktemp("replay") / "known.bag", spec)
