"""The ``paad-data synth`` command."""

from __future__ import annotations

from pathlib import Path

from paad_data.cli.main import app
from typer.testing import CliRunner

from paad_data.synth import read_truth


def test_synth_command_writes_days_and_sidecars(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, [
        "synth", str(tmp_path / "out"), "--days", "2", "--recordings-per-day", "1",
        "--minutes", "0.05", "--format", "ros2-mcap", "--seed", "4",
    ])
    assert result.exit_code == 0, result.output
    folders = sorted(p for p in (tmp_path / "out").iterdir() if p.is_dir())
    assert [p.name[:18] for p in folders] == ["rosbag2_2021_06_01", "rosbag2_2021_06_02"]
    assert all((p / "metadata.yaml").exists() for p in folders)
    assert read_truth(folders[1])["seed"] == 4
    assert "2 recording(s)" in result.output


def test_synth_command_rejects_an_unknown_format(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["synth", str(tmp_path), "--format", "hdf5"])
    assert result.exit_code != 0
    assert not list(tmp_path.iterdir())
