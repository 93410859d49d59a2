"""The end-to-end tour on a tiny synthetic set: every stage runs and leaves its outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from paad_data import names
from paad_data.demo import DemoSettings, run_demo
from paad_data.errors import UsageError


def test_demo_runs_every_stage(tmp_path: Path) -> None:
    lines: list[tuple[str, str]] = []
    settings = DemoSettings(days=2, minutes=0.4, epochs=1, test_count=1, seed=3)
    result = run_demo(tmp_path / "demo", settings, lambda stage, line: lines.append((stage, line)))
    assert [stage for stage, _ in lines] == ["synth", "extract", "split", "train", "evaluate"]
    assert result.n_samples > 0
    assert 0.0 <= result.pr_auc <= 1.0
    assert (result.dataset / names.INDEX_FILE).is_file()
    assert (result.run_dir / "best.pt").is_file()
    summary = json.loads((result.splits / names.SPLIT_SUMMARY_FILE).read_text())
    assert len(summary["splits"]["test"]["days"]) == 1
    assert len(summary["splits"]["train"]["days"]) == 1


def test_demo_refuses_a_foreign_folder(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="not a paad-data demo folder"):
        run_demo(tmp_path, DemoSettings(days=2, minutes=0.2, epochs=1, test_count=1))
