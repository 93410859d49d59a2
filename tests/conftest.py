"""Fixtures shared by every test area. Each area keeps its own in tests/<area>/conftest.py."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` beside the repository; tests that need it skip cleanly without it."""
    if not SHARED.is_dir():
        pytest.skip("../shared is not present")
    return SHARED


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
    """``cli("extract", ...)``: the ``paad-data`` console entry point (``run()``: one error
    line, the exit code), run in this process."""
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
