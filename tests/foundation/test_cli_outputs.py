"""Output locations that cannot be written: every command says so in one line naming the
option and the path, with exit code 2, before it does any work and without leaving
anything behind; and an OS error no check foresaw is one line, never an internal error."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from paad_data.errors import UsageError
from paad_data.paths import check_output_folder
from paad_data.synth import Knobs, write_recording

Cli = Callable[..., Any]  # the `cli` fixture of tests/conftest.py


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("recs")
    return write_recording(folder / "one.bag", fmt="bag", seed=0, minutes=0.1,
                           knobs=Knobs(draft_camera=True))


# Each command with OUT standing for the output location under test (and the option that
# the message names). Inputs that are never read: the check comes first.
COMMANDS: list[tuple[tuple[str, ...], str]] = [
    (("extract", "{rec}", "-o", "OUT"), "-o"),
    (("split", "ds", "--by-day", "-o", "OUT"), "-o"),
    (("train", "--dataset", "ds", "--arch", "tiny", "-o", "OUT"), "-o"),
    (("evaluate", "run/best.pt", "--split", "test.parquet", "-o", "OUT"), "-o"),
    (("replay", "{rec}", "--checkpoint", "run/best.pt", "-o", "OUT"), "-o"),
    (("replay", "{rec}", "--checkpoint", "run/best.pt", "--mcap", "OUT", "-o", "{tmp}/r"),
     "--mcap"),
    (("export-paad", "ds", "-o", "OUT"), "-o"),
    (("import-paad", "a.csv", "images", "-o", "OUT"), "-o"),
    (("synth", "OUT", "--days", "1", "--minutes", "0.1"), "OUT_DIR"),
    (("demo", "OUT"), "WORKDIR"),
    (("preview", "ds", "-o", "OUT"), "-o"),
]


def _run(cli: Cli, args: tuple[str, ...], out: str, tmp_path: Path, rec: Path) -> Any:
    given = [a.replace("OUT", out).replace("{rec}", str(rec)).replace("{tmp}", str(tmp_path))
             for a in args]
    return cli(*given)


@pytest.mark.parametrize(("args", "option"), COMMANDS, ids=lambda v: " ".join(v[:2])
                         if isinstance(v, tuple) else v)
def test_an_output_under_a_file_is_one_usage_error(cli: Cli, tmp_path: Path, recording: Path,
                                                   monkeypatch: pytest.MonkeyPatch,
                                                   args: tuple[str, ...], option: str) -> None:
    monkeypatch.chdir(tmp_path)
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    out = str(afile / "x.png" if "preview" in args else afile / "x")
    r = _run(cli, args, out, tmp_path, recording)
    assert r.code == UsageError.exit_code, r
    assert r.error_line() == (f"paad-data: error: {option} {out}: {afile} is a file, not a "
                              f"folder; choose another {option}"), r.err
    assert afile.read_text() == "not a folder"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing was made


@pytest.mark.parametrize(("args", "option"), [c for c in COMMANDS if c[1] != "--mcap"
                                               and "preview" not in c[0]],
                         ids=lambda v: " ".join(v[:2]) if isinstance(v, tuple) else v)
def test_an_output_folder_that_is_a_file_is_one_usage_error(
        cli: Cli, tmp_path: Path, recording: Path, monkeypatch: pytest.MonkeyPatch,
        args: tuple[str, ...], option: str) -> None:
    monkeypatch.chdir(tmp_path)
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    r = _run(cli, args, str(afile), tmp_path, recording)
    assert r.code == UsageError.exit_code, r
    assert r.error_line() == (f"paad-data: error: {option} {afile}: exists and is not a "
                              f"folder; choose another {option}"), r.err
    assert afile.read_text() == "not a folder"


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize(("args", "option"), COMMANDS, ids=lambda v: " ".join(v[:2])
                         if isinstance(v, tuple) else v)
def test_an_output_where_nothing_can_be_made_is_one_usage_error(
        cli: Cli, tmp_path: Path, recording: Path, monkeypatch: pytest.MonkeyPatch,
        args: tuple[str, ...], option: str) -> None:
    """/proc takes no new file, even from root (for whom a chmod 555 folder is writable)."""
    monkeypatch.chdir(tmp_path)
    out = "/proc/paad-test.png" if "preview" in args else "/proc/paad-test"
    r = _run(cli, args, out, tmp_path, recording)
    assert r.code == UsageError.exit_code, r
    assert r.error_line().startswith(f"paad-data: error: {option} {out}: cannot write in /proc ("
                                     ), r.err
    assert r.error_line().endswith(f"); choose another {option}")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="root writes in a read-only folder")
def test_a_read_only_folder_is_refused_before_anything_is_made(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(UsageError, match=r"^-o .*ro/ds: cannot write in .*ro \(Permission "
                                             r"denied\); choose another -o$"):
            check_output_folder(ro / "ds")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_a_writable_output_passes_and_leaves_nothing(tmp_path: Path) -> None:
    check_output_folder(tmp_path / "new" / "deeper")
    check_output_folder(tmp_path)
    assert list(tmp_path.iterdir()) == []  # no folder made, no probe left


def test_an_os_error_no_check_foresaw_is_one_line_with_its_own_exit_code(
        cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from paad_data.cli.main import OS_ERROR_EXIT

    import paad_data.api

    def fails(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Permission denied", str(tmp_path / "ds" / "index.parquet"))

    monkeypatch.setattr(paad_data.api, "split", fails)
    r = cli("split", tmp_path / "ds", "--by-day")
    assert r.code == OS_ERROR_EXIT == 74
    assert r.err == f"paad-data: error: {tmp_path}/ds/index.parquet: Permission denied\n"
    assert "internal error" not in r.err
    debug = cli("--debug", "split", tmp_path / "ds", "--by-day")
    assert debug.code == OS_ERROR_EXIT and "Traceback" in debug.err
