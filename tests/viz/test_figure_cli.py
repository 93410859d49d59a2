"""``--figure-format`` on train, evaluate, replay and card: the choice is offered, and train
and evaluate write their figures in the format asked (on the model tests' tiny dataset)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
from figure_files import check_figure_file
from paad_data.cli.main import app
from typer.testing import CliRunner

_spec = importlib.util.spec_from_file_location(
    "model_test_data", Path(__file__).parents[1] / "model" / "conftest.py")
assert _spec is not None and _spec.loader is not None
model_data = importlib.util.module_from_spec(_spec)
sys.modules["model_test_data"] = model_data
_spec.loader.exec_module(model_data)


@pytest.mark.parametrize("command", ["train", "evaluate", "replay", "card"])
def test_the_figure_format_is_a_choice(command: str) -> None:
    out = CliRunner().invoke(app, [command, "--help"], env={"COLUMNS": "200"})
    assert out.exit_code == 0
    assert "--figure-format" in out.output and "png" in out.output and "svg" in out.output


def test_a_format_outside_the_choices_is_refused(tmp_path: Path) -> None:
    out = CliRunner().invoke(app, ["card", str(tmp_path), "--figure-format", "jpg"])
    assert out.exit_code == 2 and "jpg" in out.output


def test_train_and_evaluate_write_the_format_asked(tmp_path: Path) -> None:
    data = model_data.write_tiny_dataset(tmp_path / "dataset", per_day=40)
    run = tmp_path / "run"
    runner = CliRunner()
    out = runner.invoke(app, ["train", "--dataset", str(data.root), "--epochs", "1",
                              "--workers", "0", "--modalities", "lidar", "-o", str(run),
                              "--figure-format", "svg"])
    assert out.exit_code == 0, out.output
    check_figure_file(run / "learning_curve.svg")
    assert not (run / "learning_curve.png").exists()
    evaluated = runner.invoke(app, ["evaluate", str(run / "best.pt"), "--split",
                                    str(data.splits / "test.parquet"), "-o",
                                    str(tmp_path / "eval"), "--figure-format", "pdf"])
    assert evaluated.exit_code == 0, evaluated.output
    for name in ("pr_curve.pdf", "score_density.pdf"):
        check_figure_file(tmp_path / "eval" / name)
