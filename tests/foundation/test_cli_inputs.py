"""A folder given where a file is read (a run folder for its checkpoint, a split folder
for one of its files, ...) is named as a folder, with the files in it to give instead;
never "no such file". The checks come before anything is read, so the files here are
empty stand-ins."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from paad_data.errors import UsageError
from paad_data.synth import Knobs, write_recording

Cli = Callable[..., Any]  # the `cli` fixture of tests/conftest.py


@pytest.fixture
def place(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A run folder with best.pt and last.pt, a split folder, a folder with an ONNX file,
    a folder of nothing, and a recording; the current folder."""
    monkeypatch.chdir(tmp_path)
    for name in ("run/best.pt", "run/last.pt", "ds/splits/default/train.parquet",
                 "ds/splits/default/test.parquet", "models/paad.onnx", "nothing/notes.txt"):
        Path(name).parent.mkdir(parents=True, exist_ok=True)
        Path(name).write_bytes(b"")
    write_recording(tmp_path / "one.bag", fmt="bag", seed=0, minutes=0.1,
                    knobs=Knobs(draft_camera=True))
    return tmp_path


RUN = "run is a folder, not a checkpoint file; give run/best.pt or run/last.pt"
SPLIT = ("--split ds/splits/default is a folder, not a split file; give "
         "ds/splits/default/train.parquet or ds/splits/default/test.parquet")


@pytest.mark.parametrize(("args", "message"), [
    (("evaluate", "run", "--split", "ds/splits/default/test.parquet"), RUN),
    (("evaluate", "nothing", "--split", "ds/splits/default/test.parquet"),
     "nothing is a folder, not a checkpoint file; it holds no best.pt or last.pt; give "
     "RUN_DIR/best.pt of a train run"),
    (("evaluate", "run/best.pt", "--split", "ds/splits/default"), SPLIT),
    (("evaluate", "run/best.pt", "--split", "ds/splits"),
     "--split ds/splits is a folder, not a split file; give a split file, e.g. "
     "DATASET/splits/default/test.parquet"),
    (("export-model", "run"), RUN),
    (("export-checkpoint", "run", "-o", "paad.pth"), RUN),
    (("replay", "one.bag", "--checkpoint", "run"), f"--checkpoint {RUN}"),
    (("replay", "one.bag", "--model", "models"),
     "models is a folder, not a model file; give models/paad.onnx"),
    (("train", "--dataset", "ds", "--init-from", "run"), f"--init-from {RUN}"),
    (("train", "--dataset", "ds", "--backbone-weights", "nothing"),
     "--backbone-weights nothing is a folder, not a weights file; give the .pth or .pt file "
     "of the weights"),
    (("train", "--dataset", "ds", "--split", "ds/splits/default/test.parquet"),
     "--split ds/splits/default/test.parquet is a file, not a split folder; give the folder "
     "holding train.parquet and test.parquet, e.g. ds/splits/default"),
    (("preview", "ds", "--split", "ds/splits/default", "-o", "p.png"), SPLIT),
    (("export-paad", "ds", "--split", "ds/splits/default", "-o", "exported"), SPLIT),
    (("import-paad", "nothing", "nothing"),
     "nothing is a folder, not a CSV file; give the published CSV (labeled_data_*.csv)"),
], ids=lambda v: " ".join(v[:1] + v[-2:-1]) if isinstance(v, tuple) else "")
def test_a_folder_where_a_file_is_read_is_named_as_one(cli: Cli, place: Path,
                                                       args: tuple[str, ...],
                                                       message: str) -> None:
    before = sorted(p.relative_to(place) for p in place.rglob("*"))
    r = cli(*args)
    assert r.code == UsageError.exit_code, r
    assert r.error_line() == f"paad-data: error: {message}"
    assert sorted(p.relative_to(place) for p in place.rglob("*")) == before
