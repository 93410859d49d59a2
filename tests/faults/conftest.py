"""Fixtures: synthetic 10 s recordings (written once per session) and an in-process CLI that
behaves as the ``paad-data`` console entry point does (``run()``: one error line, exit code)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import pytest

from paad_data.synth import Knobs, write_recording


class Synthetic(NamedTuple):
    bag: Path
    mcap: Path  # standalone MCAP, ros1 profile
    mcap_cdr: Path  # standalone MCAP, ros2 profile
    ros2: Path  # ROS2 bag folder, sqlite3


def write_synthetic(root: Path, seed: int, fmt: str, name: str, seconds: float = 10.0) -> Path:
    return write_recording(root / name, fmt=fmt, seed=seed, minutes=seconds / 60,
                           knobs=Knobs(draft_camera=True))


@pytest.fixture(scope="session")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> Synthetic:
    root = tmp_path_factory.mktemp("synthetic")
    return Synthetic(
        write_synthetic(root, 5, "bag", "field.bag"),
        write_synthetic(root, 5, "mcap", "field.mcap"),
        write_synthetic(root, 5, "mcap-cdr", "field-cdr.mcap"),
        write_synthetic(root, 5, "ros2", "field_ros2"),
    )


class CliResult(NamedTuple):
    code: int
    out: str
    err: str

    def error_line(self) -> str:
        """The one ``paad-data: error:`` line of stderr (asserting there is exactly one)."""
        assert "Traceback" not in self.err, self.err
        lines = [line for line in self.err.splitlines() if line.startswith("paad-data: error:")]
        assert len(lines) == 1, self.err
        return lines[0]


Cli = Callable[..., CliResult]


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> Cli:
    """``cli("extract", ...)``: run the console entry point in this process."""
    from paad_data.cli.main import run

    def invoke(*args: object) -> CliResult:
        capsys.readouterr()
        monkeypatch.setattr(sys, "argv", ["paad-data", *map(str, args)])
        code = 0
        try:
            run()
        except SystemExit as exc:
            code = int(exc.code or 0)
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return invoke


def extract_command(recordings: list[Path], dataset: Path, *extra: str) -> list[str]:
    """``python -m paad_data extract REC... -o DATASET --workers 1``, as a user runs it."""
    return [sys.executable, "-m", "paad_data", "extract", *map(str, recordings), "-o",
            str(dataset), "--workers", "1", *extra]


class Reference(NamedTuple):
    """Three recordings and their uninterrupted extraction (by a real process)."""

    recordings: list[Path]
    dataset: Path
    duration_s: float


@pytest.fixture(scope="session")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Reference:
    import subprocess
    import time

    root = tmp_path_factory.mktemp("three")
    recs = [write_synthetic(root, 20 + k, "bag", f"rec{k + 1}.bag") for k in range(3)]
    dataset = root / "reference"
    started = time.perf_counter()
    proc = subprocess.run(extract_command(recs, dataset), capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    return Reference(recs, dataset, time.perf_counter() - started)
