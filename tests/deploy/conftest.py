"""Deploy-test fixtures: a synthetic field of two days (real recordings, extracted and split
by day by paad-data itself), so the exported models are checked on a real test split and
replayed on a real test day."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from deploy_data import Field, build_field


@pytest.fixture(scope="session")
def field(tmp_path_factory: pytest.TempPathFactory) -> Field:
    """Two 25 s days with failures; day 1 trains, day 2 is the test split."""
    return build_field(tmp_path_factory.mktemp("field"))
