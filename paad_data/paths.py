"""Checks of the paths a command is given, made before it does any work: an output
folder that can be made and written in, and inputs of the kind asked for (a file where a
file is read, with what to give instead where a folder was given).

Files to write are checked by ``store.atomic.check_output_file``; URLs are left to the
store (``storage``), which names its own errors.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from paad_data import names
from paad_data.errors import UsageError
from paad_data.storage.location import Location, as_location, is_url
from paad_data.store.atomic import check_output_file, probe_writable

# A run folder's checkpoints (model/train.py writes them), as a folder given for one names them.
RUN_CHECKPOINTS = ("best.pt", "last.pt")
SPLIT_FILES = tuple(f"{s}.parquet" for s in (names.SPLIT_TRAIN, names.SPLIT_TEST,
                                             names.SPLIT_VAL))


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:  # a folder above that cannot be searched: as missing, the probe says why
        return False


def check_output_folder(path: Path | str, option: str = "-o") -> None:
    """Raise a ``UsageError`` naming ``option`` and ``path`` if a folder cannot be made and
    written there: ``path`` is a file, a folder above it is a file, or the nearest existing
    folder cannot be written in (a probe file is made there and removed). Nothing is
    created, so a command that fails later leaves no empty folder behind."""
    path = Path(path)
    where = f"{option} {path}"
    if _exists(path) and not path.is_dir():
        raise UsageError(f"{where}: exists and is not a folder; choose another {option}")
    above = next((p for p in (path, *path.parents) if _exists(p)), Path.cwd())
    if not above.is_dir():
        raise UsageError(f"{where}: {above} is a file, not a folder; choose another {option}")
    probe_writable(above, where, option)


def check_output(location: Location | None, option: str = "-o", *, file: bool = False) -> None:
    """``check_output_folder`` (``file``: ``check_output_file``) for a local ``location``;
    nothing for None or a URL (written locally, then uploaded)."""
    if location is None:
        return
    location = as_location(location)
    if is_url(location):
        return
    if file:
        check_output_file(Path(location), option)
    else:
        check_output_folder(Path(location), option)


def require_file(path: Path, what: str, *, shown: str | None = None, option: str = "",
                 inside: Sequence[str] = (), hint: str = "") -> None:
    """A ``UsageError`` where ``path`` is a folder: "[OPTION] X is a folder, not WHAT",
    naming the files of ``inside`` that it holds (``give X/best.pt or X/last.pt``), else
    ``hint``. A missing path is left to the reader, which says so in its own words."""
    if not path.is_dir():
        return
    name = shown or str(path)
    found = [f"{name.rstrip('/')}/{f}" for f in inside if (path / f).is_file()]
    tail = f"give {' or '.join(found)}" if found else hint
    raise UsageError(f"{option + ' ' if option else ''}{name} is a folder, not {what}"
                     + (f"; {tail}" if tail else ""))


def require_checkpoint(path: Path, *, shown: str | None = None, option: str = "") -> None:
    """``require_file`` for a checkpoint: a run folder given names its best.pt/last.pt."""
    require_file(path, "a checkpoint file", shown=shown, option=option, inside=RUN_CHECKPOINTS,
                 hint="it holds no best.pt or last.pt; give RUN_DIR/best.pt of a train run")


def require_split_file(path: Path, *, shown: str | None = None, option: str = "--split") -> None:
    """``require_file`` for a split file: a split folder given names its files."""
    require_file(path, "a split file", shown=shown, option=option, inside=SPLIT_FILES,
                 hint="give a split file, e.g. DATASET/splits/default/test.parquet")
