"""``paad-data replay`` end to end with a real checkpoint (an untrained tiny PAAD)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from replay_recount import read_scores, recount


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    import torch

    from paad_data.model.checkpoint import save_checkpoint
    from paad_data.model.network import PAAD, ModelConfig
    from paad_data.model.train_config import TrainConfig

    torch.manual_seed(1)
    root = tmp_path_factory.mktemp("run")
    config = TrainConfig(dataset=root / "gone", split=root / "gone" / "splits",
                         model=ModelConfig(arch="tiny"))
    return save_checkpoint(root / "best.pt", PAAD(config.model), config, epoch=1, metrics={})


def test_replay_command(cli, monkeypatch, capsys, caplog, known_bag, checkpoint, tmp_path) -> None:
    out = tmp_path / "out"
    code, stdout, stderr = cli("replay", str(known_bag), "--checkpoint",
                                str(checkpoint), "--baseline", "lidar", "--threshold", "0.3",
                                "-o", str(out))
    assert code == 0, stderr
    assert "holds no stored config" in caplog.text  # the training dataset is gone: defaults
    assert "known.bag" in stdout and "lidar" in stdout and "steps/s" in stdout
    report = json.loads((out / "report.json").read_text())
    assert report["settings"]["threshold"] == 0.3 and report["checkpoint"] == str(checkpoint)
    timing = report["timing"]
    assert timing["scored"] == 161 and timing["per_step_ms"]["model"] > 0
    rows = read_scores(out / "scores.csv")["known.bag"]
    assert sum(row["p0"] != "" for row in rows) == 161
    for detector in ("paad", "lidar"):
        again = recount(rows, detector, threshold=0.3, consecutive=3, window_s=5.0)
        counts = report["recordings"][0]["detectors"][detector]
        assert {k: counts[k] for k in again if k != "disengagements_ns"} == \
            {k: again[k] for k in again if k != "disengagements_ns"}
    assert (out / "timelines" / "known.bag.png").stat().st_size > 10_000


@pytest.mark.parametrize(("args", "code", "text"), [
    (["--gamma", "0"], 2, "--gamma 0.0: give a discount in (0, 1]"),
    (["--consecutive", "0"], 2, "--consecutive 0"),
    (["--baseline", "sonar"], 2, "'sonar' is not one of 'lidar'"),
])
def test_bad_options(cli, monkeypatch, capsys, known_bag, checkpoint, tmp_path, args, code,
                     text) -> None:
    got, _, stderr = cli("replay", str(known_bag), "--checkpoint",
                          str(checkpoint), "-o", str(tmp_path / "o"), *args)
    assert got == code
    lines = stderr.strip().splitlines()
    if "is not one of" in text:  # a choice: click's usage error, its "Error:" line last
        assert "Traceback" not in stderr and text in lines[-1]
        assert lines[-1].startswith("Error: Invalid value for '--baseline'")
    else:
        assert text in stderr and len(lines) == 1


def test_missing_checkpoint(cli, monkeypatch, capsys, known_bag, tmp_path) -> None:
    code, _, stderr = cli("replay", str(known_bag), "--checkpoint",
                           str(tmp_path / "nope.pt"), "-o", str(tmp_path / "o"))
    assert code == 12 and "no such checkpoint" in stderr
    assert not (tmp_path / "o" / "report.json").exists()
