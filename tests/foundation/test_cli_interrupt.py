"""Ctrl-C: one ``paad-data: interrupted`` line saying what was done and how to go on, exit
code 130 (typer alone would exit 130 silently)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from paad_data.synth import Knobs, write_recording

# The command in a child process whose second extract_recording call waits (having made
# MARKER) for the SIGINT the test sends.
_BLOCKING = """
import sys, time, pathlib
import paad_data.extraction.executors as executors
real, calls, marker = executors.extract_recording, [], pathlib.Path(sys.argv[1])
def blocking(*args, **kwargs):
    calls.append(1)
    if len(calls) == 2:
        marker.touch()
        time.sleep(120)
    return real(*args, **kwargs)
executors.extract_recording = blocking
sys.argv = ["paad-data", *sys.argv[2:]]
from paad_data.cli.main import run
run()
"""


def _interrupt_when(marker: Path, args: list[str]) -> subprocess.CompletedProcess[str]:
    proc = subprocess.Popen([sys.executable, "-c", _BLOCKING, str(marker), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not marker.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            out, err = proc.communicate()
            pytest.fail(f"the command did not reach its second recording:\n{out}\n{err}")
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process")
def test_an_interrupted_extract_says_how_many_recordings_are_done(tmp_path: Path) -> None:
    folder = tmp_path / "recs"
    for d in range(3):
        write_recording(folder / f"day{d}.bag", fmt="bag", seed=d, minutes=0.1, day_index=d,
                        knobs=Knobs(draft_camera=True))
    ds = tmp_path / "ds"
    done = _interrupt_when(tmp_path / "marker",
                           ["extract", str(folder), "-o", str(ds), "--workers", "1"])
    assert done.returncode == 130, done.stderr
    assert done.stderr.splitlines()[-1] == (
        "paad-data: interrupted; 1 of 3 recordings extracted (dataset.json lists the others "
        "as left out until a run finishes them); rerun the same command to finish (what is "
        "done is kept)"), done.stderr
    assert done.stderr.count("paad-data: interrupted") == 1 and "Traceback" not in done.stderr
    assert "━" not in done.stderr  # the progress display went with the run
    assert "samples from" not in done.stdout  # no summary that looks like a finished run
    assert set(pq.read_table(ds / "index.parquet")["recording"].to_pylist()) == {"day0.bag"}
    # The dataset does not pass for complete: dataset.json names the two left, validate
    # warns, and a run that finishes them clears the mark.
    import json

    from paad_data.store.validate import validate_dataset

    left = json.loads((ds / "dataset.json").read_text())["left_out"]
    assert sorted(Path(p).name for p in left) == ["day1.bag", "day2.bag"]
    (warning,) = [w for w in validate_dataset(ds).warnings if "did not extract" in w]
    assert "2 of the recordings" in warning and "rerun it to finish" in warning
    from paad_data.extraction.run import extract

    extract([folder / "day1.bag"], ds, workers=1)  # one of the two: the other stays listed
    left = json.loads((ds / "dataset.json").read_text())["left_out"]
    assert [Path(p).name for p in left] == ["day2.bag"]
    extract([folder], ds, workers=1)
    assert "left_out" not in json.loads((ds / "dataset.json").read_text())
    assert not [w for w in validate_dataset(ds).warnings if "did not extract" in w]


def test_an_interrupt_elsewhere_is_one_line_too(monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A command without its own note: the plain line, not typer's silent exit."""
    from paad_data.cli.main import run

    import paad_data.api

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(paad_data.api, "split", interrupted)
    monkeypatch.setattr(sys, "argv", ["paad-data", "split", "nowhere", "--by-day"])
    with pytest.raises(SystemExit) as caught:
        run()
    assert caught.value.code == 130
    assert capsys.readouterr().err == "paad-data: interrupted\n"


def test_an_interrupt_a_library_turned_into_its_own_error_is_an_interrupt(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """Ctrl-C during a pybind11 module's import surfaces as ``ImportError: initialization
    failed`` raised from the KeyboardInterrupt: still the interrupt line, not an internal
    error."""
    from paad_data.cli.main import run

    import paad_data.api

    def interrupted(*args: object, **kwargs: object) -> None:
        err = ImportError("initialization failed")
        err.__cause__ = KeyboardInterrupt()  # as pybind11's raise_from sets it
        raise err

    monkeypatch.setattr(paad_data.api, "split", interrupted)
    monkeypatch.setattr(sys, "argv", ["paad-data", "split", "nowhere", "--by-day"])
    with pytest.raises(SystemExit) as caught:
        run()
    assert caught.value.code == 130
    assert capsys.readouterr().err == "paad-data: interrupted\n"


def test_an_error_not_caused_by_an_interrupt_stays_an_error() -> None:
    from paad_data.errors import caused_by_interrupt

    err = ImportError("y")
    err.__cause__ = ValueError("x")
    err.__context__ = RuntimeError("z")
    assert not caused_by_interrupt(err)
    err.__context__.__context__ = KeyboardInterrupt()
    assert caused_by_interrupt(err)  # anywhere in the chain
    assert caused_by_interrupt(KeyboardInterrupt())
