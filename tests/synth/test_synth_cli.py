"""The ``paad-data synth`` command."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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


def test_a_fault_past_the_recording_is_refused_and_one_overrunning_it_clipped(
        tmp_path: Path, cli: Any) -> None:
    from paad_data import errors

    # --minutes 0.2: 12 s
    for fault in ("camera_freeze:20:100", "lidar_blind:12:13", "clock_jump:12:5"):
        r = cli("synth", tmp_path / "late", "--days", "1", "--minutes", "0.2", "--fault", fault)
        assert r.code == errors.UsageError.exit_code, (fault, r)
        line = r.error_line()
        assert f"fault {fault.split(':')[0]}" in line and "12 s recording" in line, line
        assert not (tmp_path / "late").exists()
    r = cli("synth", tmp_path / "out", "--days", "1", "--minutes", "0.2",
            "--fault", "camera_freeze:10:100", "--fault", "lidar_blind:2:4")
    assert r.code == 0, r
    (rec,) = [p for p in (tmp_path / "out").iterdir() if p.suffix == ".bag"]
    freeze, blind = read_truth(rec)["faults"]
    assert freeze["end"]["s"] == 100 and freeze["clipped_at"]["s"] == 12
    assert freeze["messages"]["camera"]["last"]["s"] < 12
    assert "clipped_at" not in blind
