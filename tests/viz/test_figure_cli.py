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


def _quiet_run(*args: str) -> str:
    """``paad-data ARGS`` in a child process (where the command line sets up logging as a
    user's shell sees it); its stderr, after checking it succeeded."""
    import subprocess

    done = subprocess.run([sys.executable, "-m", "paad_data", *args], capture_output=True,
                          text=True, check=False, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stderr


# What fontTools logs as it subsets a PDF's fonts, and matplotlib's font manager at DEBUG.
_BACK_END_LINES = ("pruned", "Glyph IDs", "subsetting", "subsetted", "findfont", "FontEntry")


def test_pdf_figures_print_no_font_subsetting_lines(tmp_path: Path) -> None:
    from paad_data.extraction.run import extract
    from paad_data.synth import synthesize

    data = model_data.write_tiny_dataset(tmp_path / "dataset", per_day=40)
    run = tmp_path / "run"
    logs = [_quiet_run("train", "--dataset", str(data.root), "--epochs", "1", "--workers", "0",
                       "--modalities", "lidar", "-o", str(run), "--figure-format", "pdf")]
    evaluate = ("evaluate", str(run / "best.pt"), "--split", str(data.splits / "test.parquet"),
                "-o", str(tmp_path / "eval"), "--figure-format", "pdf")
    logs += [_quiet_run(*evaluate), _quiet_run("-v", *evaluate)]
    recordings = synthesize(tmp_path / "rec", days=1, recordings_per_day=1, minutes=0.1,
                            fmt="bag", seed=0)
    extract(recordings, tmp_path / "ds", workers=1)
    logs.append(_quiet_run("card", str(tmp_path / "ds"), "--n", "0", "--figure-format", "pdf"))
    assert (run / "learning_curve.pdf").is_file() and (tmp_path / "eval" / "pr_curve.pdf").is_file()
    assert (tmp_path / "ds" / "card" / "timeline.pdf").is_file()
    for text in logs:
        noisy = [line for line in text.splitlines() if any(s in line for s in _BACK_END_LINES)]
        assert not noisy, noisy[:5]
    assert "DEBUG: " in logs[2]  # -v still shows paad-data's own detail
