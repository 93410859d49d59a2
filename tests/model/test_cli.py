"""``paad-data train`` and ``paad-data evaluate`` end to end on the tiny dataset."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from paad_data.cli import main

from paad_data.store.splits import read_split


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
    assert "arch paad, recipe paper: 1 epochs, batch 16" in out.stderr
    assert "no GPU in use" not in out.stderr  # LiDAR only: no ResNet-18 to warn about
    assert "best test PR-AUC" in out.stdout
    config = json.loads((run / "config.json").read_text())
    n_train = len(read_split(tiny_dataset.root, tiny_dataset.splits / "train.parquet"))
    assert config["recipe"] == "paper" and config["model"]["arch"] == "paad"
    assert config["alpha"] == pytest.approx(0.01 * math.ceil(n_train / 16))
    assert (config["lr"], config["weight_decay"], config["batch_size"]) == (5e-4, 1.5e-4, 16)
    assert config["bce_reduction"] == "sum" and config["amp"] is False
    assert config["model"]["freeze_backbone"] is True and config["model"]["bn_frozen"] is False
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
    assert fusion.returncode == 2 and "'--fusion'" in fusion.stderr and "'sum'" in fusion.stderr
    assert "'attention', 'mlp'" in fusion.stderr  # the choices, named
    loader = cli("train", "--loader", "fibres", cwd=tmp_path)
    assert loader.returncode == 2 and "'--loader'" in loader.stderr and "fibres" in loader.stderr


@pytest.fixture
def captured(monkeypatch):
    """The TrainConfig that ``paad-data train`` resolves, without training."""
    import paad_data.model.train as train_module

    seen = {}

    def fake(config, run_dir, progress=None, *, resume=False, figure_format="png"):
        seen["config"] = config
        raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "train", fake)
    return seen


def test_train_with_no_options_is_the_paper(cli, captured, tiny_dataset, tmp_path) -> None:
    (tmp_path / "dataset").symlink_to(tiny_dataset.root)
    out = cli("train", "--device", "cpu", cwd=tmp_path)
    assert out.returncode == 130
    config = captured["config"]
    assert (config.recipe, config.model.arch, config.epochs) == ("paper", "paad", 50)
    assert (config.lr, config.weight_decay, config.batch_size) == (5e-4, 1.5e-4, 16)
    assert config.alpha is None  # 0.01 x batches per epoch, resolved when training starts
    assert config.model.freeze_backbone and not config.model.bn_frozen and not config.amp
    assert config.model.modalities == ("camera", "lidar") and config.model.fusion == "attention"
    assert "arch paad, recipe paper: 50 epochs" in out.stderr
    assert "trunk and conv frozen (BatchNorm updating)" in out.stderr
    assert "no GPU in use" in out.stderr and "--arch tiny" in out.stderr


def test_flags_override_the_recipe(cli, captured, tiny_dataset, tmp_path) -> None:
    (tmp_path / "dataset").symlink_to(tiny_dataset.root)
    out = cli("train", "--unfreeze", "--epochs", "3", "--alpha", "2", "--lr", "1e-3",
              "--weight-decay", "0", "--batch-size", "8", "--amp", cwd=tmp_path)
    assert out.returncode == 130
    config = captured["config"]
    assert (config.recipe, config.epochs, config.alpha, config.lr) == ("paper", 3, 2.0, 1e-3)
    assert (config.weight_decay, config.batch_size, config.amp) == (0.0, 8, True)
    assert not config.model.freeze_backbone
    tiny = cli("train", "--arch", "tiny", cwd=tmp_path)
    config = captured["config"]
    assert (config.recipe, config.model.arch, config.epochs, config.alpha) == \
        ("scratch", "tiny", 20, 10.0)
    assert not config.model.freeze_backbone and "no GPU in use" not in tiny.stderr
    frozen = cli("train", "--arch", "paad", "--recipe", "scratch", "--freeze", "--bn-frozen",
                 cwd=tmp_path)
    assert frozen.returncode == 130
    config = captured["config"]
    assert config.model.freeze_backbone and config.model.bn_frozen and config.epochs == 20
    assert "BatchNorm fixed" in frozen.stderr


def test_a_splits_training_file_stands_for_its_folder(cli, captured, tiny_dataset,
                                                       tmp_path) -> None:
    out = cli("train", "--dataset", str(tiny_dataset.root), "--arch", "tiny", "--split",
              str(tiny_dataset.splits / "train.parquet"), "-o", str(tmp_path / "run"),
              cwd=tmp_path)
    assert out.returncode == 130, out.stderr  # the stand-in for training stops it
    assert captured["config"].split == tiny_dataset.splits.resolve()


def test_flag_names_come_from_the_cli(cli, tiny_dataset, tmp_path) -> None:
    (tmp_path / "dataset").symlink_to(tiny_dataset.root)
    for args, text in ((("--modalities", "radar"), "modalities radar"),
                       (("--arch", "resnet50"), "'--arch': 'resnet50' is not one of"),
                       (("--recipe", "fast"), "'--recipe': 'fast' is not one of")):
        out = cli("train", *args, cwd=tmp_path)
        assert out.returncode == 2 and text in out.stderr, out.stderr
    gone = cli("train", "--shuffle-labels", cwd=tmp_path)
    assert gone.returncode != 0 and "No such option: --shuffle-labels" in gone.stderr


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process")
def test_an_interrupted_train_points_to_resume(tiny_dataset, tmp_path) -> None:
    """Ctrl-C after an epoch: one line naming the epoch kept and the --resume to go on."""
    import signal
    import subprocess
    import time

    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "paad_data", "train", "--dataset", str(tiny_dataset.root),
         "--arch", "tiny", "--modalities", "lidar", "--workers", "1", "--epochs", "500",
         "-o", str(run)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not (run / "metrics.csv").is_file():  # written after last.pt, each epoch
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    last = err.splitlines()[-1]
    kept = (run / "metrics.csv").read_text().count("\n") - 1
    assert last == (f"paad-data: interrupted; {run} keeps epoch {kept} of 500 (last.pt); "
                    f"continue with `paad-data train --resume {run}`"), err
    assert err.count("paad-data: interrupted") == 1 and "Traceback" not in err
    assert "" not in err.splitlines()  # no empty line where the bars were cleared
    assert "best test PR-AUC" not in out
