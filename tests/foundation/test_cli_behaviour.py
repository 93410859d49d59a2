"""The command line as a new user meets it: usage errors, a failed first extraction, the
project's dataset folder, and commands whose modules load only when they run."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from paad_data import names
from paad_data.synth import Knobs, write_recording

Cli = Callable[..., Any]  # the `cli` fixture of tests/conftest.py


@pytest.mark.parametrize(("args", "hint"), [
    (("validate", "--bogus"), "Try 'paad-data validate --help'"),
    (("split", "--test-count", "abc"), "Try 'paad-data split --help'"),
    (("bogus-command",), "Try 'paad-data --help'"),
])
def test_usage_errors_are_usage_errors(cli: Cli, args: tuple[str, ...], hint: str) -> None:
    r = cli(*args)
    assert r.code == 2, r
    assert hint in r.err
    assert "internal error" not in r.err and "Traceback" not in r.err


def test_a_failed_first_extraction_leaves_no_dataset(cli: Cli, tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 300)
    r = cli("extract", garbage, "-o", tmp_path / "new_folder")
    assert r.code != 0 and str(garbage) in r.err
    assert not (tmp_path / "new_folder").exists()
    given = tmp_path / "empty_given"
    given.mkdir()
    assert cli("extract", garbage, "-o", given).code != 0
    assert list(given.iterdir()) == []  # the user's folder stays, as it was


def _recordings(folder: Path, days: int) -> list[Path]:
    knobs = Knobs(failure_every_s=6.0, weediness=0.9, draft_camera=True)
    return [write_recording(folder / f"day{d}.bag", fmt="bag", seed=d, minutes=0.3,
                            day_index=d, knobs=knobs) for d in range(days)]


def test_a_failed_later_extraction_leaves_the_dataset_as_it_was(cli: Cli, tmp_path: Path
                                                                ) -> None:
    (good,) = _recordings(tmp_path / "recs", 1)
    ds = tmp_path / "ds"
    assert cli("extract", good, "-o", ds).code == 0
    before = {p.relative_to(ds): p.read_bytes() for p in ds.rglob("*") if p.is_file()}
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 300)
    assert cli("extract", garbage, "-o", ds).code != 0
    after = {p.relative_to(ds): p.read_bytes() for p in ds.rglob("*") if p.is_file()}
    assert after == before


def test_every_command_finds_the_dataset_of_paad_toml(cli: Cli, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    recordings = _recordings(tmp_path / "recs", 3)
    project = tmp_path / "project"
    project.mkdir()
    (project / names.PROJECT_CONFIG_FILE).write_text('[dataset]\ndir = "field-data"\n')
    monkeypatch.chdir(project)
    for args in (("extract", *recordings), ("split", "--by-day"), ("validate",),
                 ("card",), ("export-paad", "-o", "exported")):
        r = cli(*args)
        assert r.code == 0, (args, r)
    assert not (project / names.DEFAULT_DATASET_DIR).exists()
    data = project / "field-data"
    assert (data / names.INDEX_FILE).is_file()
    assert (data / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME / "train.parquet").is_file()
    assert (data / "README.md").is_file()
    assert any((project / "exported").glob("*.csv"))


def _imported_after(*args: str) -> set[str]:
    code = ("import sys\nfrom paad_data.cli.main import app\n"
            f"try:\n    app({list(args)!r}, standalone_mode=False)\nexcept SystemExit:\n    pass\n"
            "print(' '.join(sorted(m for m in sys.modules if m.startswith('paad_data'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return set(out.stdout.split())


def test_help_and_version_import_no_command() -> None:
    for args in (("--version",), ("--help",)):
        loaded = _imported_after(*args)
        commands = {m for m in loaded
                    if m.startswith("paad_data.cli.") and m != "paad_data.cli.main"}
        assert not commands, (args, commands)
        heavy = ("paad_data.synth", "paad_data.splitting", "paad_data.extraction")
        assert not any(m.startswith(heavy) for m in loaded)
    assert "paad_data.cli.split" in _imported_after("split", "--help")


def test_every_command_module_is_listed() -> None:
    import pkgutil

    import paad_data.cli
    from paad_data.cli.main import COMMANDS

    modules = {m.name for m in pkgutil.iter_modules(paad_data.cli.__path__)
               if m.name != "main" and not m.name.startswith("_")}
    assert modules == {module for module, _ in COMMANDS.values()}


def test_version_answers_without_the_command_line_machinery() -> None:
    code = ("import sys\nsys.argv = ['paad-data', '--version']\n"
            "from paad_data.cli._entry import run\nrun()\n"
            "print('typer' in sys.modules, 'click' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[:2] == ["paad-data", paad_data_version()]
    assert out[2:] == ["False", "False"]


def paad_data_version() -> str:
    import paad_data

    return paad_data.__version__


def test_inspect_reports_every_recording_then_exits_with_the_first_failure(
        cli: Cli, tmp_path: Path) -> None:
    from paad_data import errors

    folder = tmp_path / "recs"
    write_recording(folder / "good.bag", fmt="bag", seed=0, minutes=0.1,
                    knobs=Knobs(draft_camera=True))
    (folder / "a-empty.bag").write_bytes(b"")
    (folder / "z-empty.bag").write_bytes(b"")
    r = cli("inspect", folder)
    assert r.code == errors.NotARecordingError.exit_code, r
    assert "good.bag" in r.out  # the readable one is still reported
    lines = [line for line in r.err.splitlines() if "empty.bag" in line]
    assert len(lines) == 2, r.err
    for line in lines:  # the convention of every error; the path once
        assert line.startswith("paad-data: error: "), line
        assert line.count("empty.bag") == 1 and "file is empty" in line, line
    r = cli("inspect", folder / "a-empty.bag")
    assert r.code == errors.NotARecordingError.exit_code
    assert "a-empty.bag: file is empty" in r.error_line()


def test_debug_shows_the_traceback_and_keeps_the_exit_code(cli: Cli, tmp_path: Path) -> None:
    from paad_data import errors

    empty = tmp_path / "zero.bag"
    empty.write_bytes(b"")
    plain = cli("extract", empty, "-o", tmp_path / "ds")
    debug = cli("--debug", "extract", empty, "-o", tmp_path / "ds")
    assert plain.code == debug.code == errors.NotARecordingError.exit_code != 1
    assert "Traceback" not in plain.err and "Traceback" in debug.err
    assert "paad-data: error: " in debug.err


def test_help_names_arguments_as_the_docstrings_do_and_flags_take_no_value() -> None:
    """Each command's usage line names its arguments in capitals, as its docstring and the
    docs do (not typer's lower-case parameter names), as click shows them (``RECORDINGS...``,
    ``CHECKPOINT``, ``[DATASET]``; not typer's ``{CHECKPOINT}``); no option or argument
    shows a Python type (``<list[str]>``); a flag shows no metavar."""
    import re

    from paad_data.cli.main import COMMANDS, app
    from typer.testing import CliRunner

    shown: dict[str, str] = {}
    for command in COMMANDS:
        out = CliRunner().invoke(app, [command, "--help"], env={"COLUMNS": "200"})
        assert out.exit_code == 0, (command, out.output)
        usage = out.output.splitlines()[0]
        assert usage.startswith(f"Usage: paad-data {command} [OPTIONS]"), usage
        positionals = usage.split("[OPTIONS]", 1)[1]
        assert "{" not in positionals and "}" not in positionals, usage
        names_shown = re.findall(r"[A-Za-z_]+", positionals)
        assert all(name.isupper() for name in names_shown), (command, usage)
        shown[command] = positionals.strip()
        assert "<bool>" not in out.output, command
        options = [line for line in out.output.splitlines() if line.lstrip().startswith("-")]
        assert not any("<list[" in line for line in options), (command, options)
        listed = out.output.split("Arguments:", 1)[1].split("Options:", 1)[0] \
            if "Arguments:" in out.output else ""
        assert "<" not in listed, (command, listed)  # no <list[str]>, <str> or <path>
    assert shown["extract"] == "[RECORDINGS]..." and shown["inspect"] == "RECORDINGS..."
    assert shown["replay"] == "RECORDINGS..." and shown["evaluate"] == "CHECKPOINT"
    assert shown["split"] == "[DATASET]" and shown["import-paad"] == "CSV_FILE IMAGES_DIR"


def test_a_value_outside_the_choices_is_named_without_the_validators_category(cli) -> None:
    got = cli("train", "--device", "tpu")
    assert got.code == 2 and got.out == ""
    assert "Invalid value for '--device': 'tpu' is not one of 'auto', 'cpu', 'cuda'" in got.err
    assert "Value error" not in got.err and "Traceback" not in got.err


def test_log_lines_name_the_urls_local_copies_stand_for(monkeypatch, tmp_path) -> None:
    """A warning logged while a command reads a staged copy names the URL the user gave."""
    import logging

    from paad_data.cli import _storage
    from paad_data.cli.main import LOG_FORMAT, _ShownFormatter

    from paad_data.storage.session import Locations

    where = Locations()
    staged = tmp_path / "paad-remote-1" / "run.mcap"
    where._name(staged, "s3://bucket/field/run.mcap")
    monkeypatch.setattr(_storage, "_sessions", [where])
    record = logging.LogRecord("paad_data.recording", logging.WARNING, __file__, 1,
                               "%s: the chunk at byte 10 is damaged", (str(staged),), None)
    line = _ShownFormatter(LOG_FORMAT).format(record)
    assert line == "WARNING: s3://bucket/field/run.mcap: the chunk at byte 10 is damaged"
    # A record's own lines (a traceback with -v) are kept; a signed URL's query is cut.
    try:
        int("  indented detail")
    except ValueError as err:
        failed = logging.LogRecord("paad_data", logging.DEBUG, __file__, 1,
                                   "fetching https://h/k?X-Amz-Signature=abc failed", (),
                                   (ValueError, err, err.__traceback__))
    text = _ShownFormatter(LOG_FORMAT).format(failed)
    assert text.startswith("DEBUG: fetching https://h/k failed\nTraceback (most recent")
    assert text.endswith("invalid literal for int() with base 10: '  indented detail'")
    assert "Signature" not in text


@pytest.mark.parametrize("suffix", [".bag", ".mcap"])
def test_a_damaged_recording_is_one_line_on_stderr(tmp_path: Path, suffix: str) -> None:
    """The readers' notes on how they fell back to scanning are debug lines: without -v, a
    recording that cannot be read prints its error line and nothing else."""
    magic = b"#ROSBAG V2.0\n" if suffix == ".bag" else b"\x89MCAP0\r\n"
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(magic + b"\x13\x00\x00\x00" + bytes(range(256)) * 12)
    done = subprocess.run([sys.executable, "-m", "paad_data", "inspect", str(bad)],
                          capture_output=True, text=True, check=False, timeout=120)
    assert done.returncode != 0 and done.stdout == ""
    assert done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"paad-data: error: {bad}: ")


def test_a_folder_without_recordings_is_an_error_before_anything_is_written(
        cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from paad_data import errors

    monkeypatch.chdir(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "README.txt").write_text("no recording here")
    for given in (empty, tmp_path / "notes"):
        r = cli("extract", given, "-o", tmp_path / "ds")
        assert r.code == errors.UsageError.exit_code == 2, r
        assert r.error_line() == (f"paad-data: error: no recordings found in {given} (ROS1 .bag "
                                  "files, ROS2 bag folders, .mcap files)")
        assert r.out == "" and not (tmp_path / "ds").exists()
    assert cli("inspect", empty).error_line() == cli("extract", empty).error_line()
    assert not (tmp_path / "dataset").exists()


def test_tables_written_to_a_pipe_are_not_cut_to_the_terminal_width(
        cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Piped output (here: captured) holds every topic name and column whole; a terminal
    keeps its width."""
    import io

    from paad_data.cli._common import _Console

    monkeypatch.setenv("COLUMNS", "80")  # rich's width for a pipe, unless told otherwise
    bag = write_recording(tmp_path / "field-recording-of-a-long-day.bag", fmt="bag", seed=0,
                          minutes=0.1, knobs=Knobs(draft_camera=True))
    r = cli("inspect", bag)
    assert r.code == 0, r
    assert "/terrasentia/usb_cam_node/rotated/compressed" in r.out
    assert "sensor_msgs/msg/CompressedImage" in r.out and "rate_hz" in r.out
    assert "…" not in r.out
    assert max(len(line) for line in r.out.splitlines()) > 80
    terminal = _Console(file=io.StringIO(), force_terminal=True)
    assert terminal.width == 80


def test_a_failed_extract_leaves_its_error_line_alone_on_stderr(cli: Cli, tmp_path: Path) -> None:
    """The progress display is cleared when the command fails: no 'all ━━━ 0 samples'."""
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 300)
    r = cli("extract", garbage, "-o", tmp_path / "ds")
    assert r.code != 0
    assert r.err.splitlines() == [r.error_line()], r.err
    r = cli("extract", garbage, "-o", tmp_path / "afile" / "ds", "--config", tmp_path)
    assert r.err.splitlines() == [r.error_line()], r.err


def _run(*args: object) -> subprocess.CompletedProcess[str]:
    """``paad-data ARGS`` in a child process: its logging set up as in a user's shell."""
    return subprocess.run([sys.executable, "-m", "paad_data", *map(str, args)],
                          capture_output=True, text=True, check=False, timeout=300)


def test_a_recording_that_fails_among_others_is_reported_once(tmp_path: Path) -> None:
    from paad_data import errors

    folder = tmp_path / "recs"
    _recordings(folder, 1)
    (folder / "garbage.bag").write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 300)
    done = _run("extract", folder, "-o", tmp_path / "ds", "--workers", "1")
    assert done.returncode == errors.IncompleteRunError.exit_code, done.stderr
    assert (done.stdout + done.stderr).count("no complete message could be recovered") == 1
    assert f"{folder}/garbage.bag: failed: TruncatedRecordingError: " in done.stderr
    assert done.stderr.splitlines()[-1] == (
        f"paad-data: error: {tmp_path}/ds: 1 of 2 recording(s) failed (listed above), the "
        "index holds the other 1; fix them and rerun (done ones are kept)")


def test_inspect_states_a_recordings_warning_once(tmp_path: Path) -> None:
    (bag,) = _recordings(tmp_path / "recs", 1)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(bag.read_bytes()[: bag.stat().st_size * 2 // 3])
    done = _run("inspect", cut)
    assert done.returncode == 0, done.stderr
    said = [line for line in (done.stdout + done.stderr).splitlines() if "truncated" in line]
    assert len(said) == 1 and said[0].startswith("  warning: truncated: the last "), said
    assert done.stderr == ""
