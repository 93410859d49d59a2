"""``paad-data train`` and ``paad-data evaluate`` end to end on the tiny dataset."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from paad_data.cli import main


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def cli(monkeypatch, capsys):
    """Run ``paad-data ARGS`` in this process (torch is imported once), in ``cwd``."""
    monkeypatch.setenv("COLUMNS", "200")

    def run(*args: str, cwd: Path) -> Result:
        monkeypatch.chdir(cwd)
        monkeypatch.setattr(sys, "argv", ["paad-data", *args])
        code = 0
        try:
            main.run()
        except SystemExit as exc:
            code = int(exc.code or 0)
        out = capsys.readouterr()
        return Result(code, out.out, out.err)

    return run


def test_train_then_evaluate(cli, tiny_dataset, tmp_path) -> None:
    run = tmp_path / "run"
    out = cli("train", "--dataset", str(tiny_dataset.root), "--epochs", "1", "--workers", "1",
               "--modalities", "lidar", "-o", str(run), cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "falling back to the tiny image backbone" in out.stderr
    assert "--backbone resnet18" in out.stderr
    assert "best test PR-AUC" in out.stdout
    assert (run / "best.pt").is_file() and (run / "learning_curve.png").is_file()

    again = cli("train", "--dataset", str(tiny_dataset.root), "-o", str(run), cwd=tmp_path)
    assert again.returncode == 2 and "--resume" in again.stderr

    resumed = cli("train", "--resume", str(run), "--epochs", "2", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert (run / "metrics.csv").read_text().count("\n") == 3  # header and two epochs

    split = tiny_dataset.splits / "test.parquet"
    report = cli("evaluate", str(run / "best.pt"), "--split", str(split), "--json",
                  "-o", str(tmp_path / "eval"), cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    data = json.loads(report.stdout)
    assert data["days"][0]["name"] == "2020-09-04"
    assert 0.0 <= data["overall"]["pr_auc"] <= 1.0
    assert (tmp_path / "eval" / "pr_curve.png").is_file()
    table = cli("evaluate", str(run / "best.pt"), "--split", str(split), cwd=tmp_path)
    assert table.returncode == 0 and "overall" in table.stdout and "PR-AUC" in table.stdout


def test_defaults_and_errors_are_one_line(cli, tiny_dataset, tmp_path) -> None:
    # With no arguments it looks for ./dataset with its splits/default.
    missing = cli("train", cwd=tmp_path)
    assert missing.returncode == 10
    assert "dataset" in missing.stderr and "Traceback" not in missing.stderr
    bad = cli("evaluate", str(tmp_path / "none.pt"), "--split", "x.parquet", cwd=tmp_path)
    assert bad.returncode == 12 and "no such checkpoint" in bad.stderr
    (tmp_path / "dataset").symlink_to(tiny_dataset.root)
    fusion = cli("train", "--fusion", "sum", cwd=tmp_path)
    assert fusion.returncode == 2 and "--fusion sum" in fusion.stderr
    loader = cli("train", "--loader", "fibres", cwd=tmp_path)
    assert loader.returncode == 2 and "--loader fibres" in loader.stderr
