"""Atomic replacement of one file or folder: written under a temporary name beside the
target and renamed over it when complete, so that a kill leaves the old version or the
new one, never half of one. Every writer of a dataset file uses these (the index,
dataset.json, split folders, the published split)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

from paad_data import names
from paad_data.errors import UsageError


def replace_file(target: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` a file beside ``target``, then rename it over ``target``."""
    tmp = target.with_name(f"{names.TMP_PREFIX}{target.name}")
    try:
        write(tmp)
        tmp.replace(target)
    finally:
        tmp.unlink(missing_ok=True)


def check_output_file(path: Path, option: str = "-o", example: str = "") -> None:
    """Raise a ``UsageError`` naming ``option`` and ``path`` if a file cannot be written
    there: ``path`` is a folder, a folder above it is a file, or its folder cannot be
    created or written in (a probe file is made and removed). Nothing is left behind
    but the missing folders, which are made."""
    where = f"{option} {path}"
    if path.is_dir():
        raise UsageError(f"{where}: is a folder; give the file to write"
                         + (f", e.g. {path / example}" if example else ""))
    parent = path.parent
    above = next((p for p in (parent, *parent.parents) if p.exists()), None)
    if above is not None and not above.is_dir():
        raise UsageError(f"{where}: {above} is a file, not a folder; choose another {option}")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"{where}: cannot create the folder {parent} "
                         f"({err.strerror or err}); choose another {option}") from None
    probe_writable(parent, where, option, f"{path.name}-probe")


def probe_writable(folder: Path, where: str, option: str, stem: str = "probe") -> None:
    """A ``UsageError`` (``WHERE: cannot write in FOLDER (why); choose another OPTION``)
    unless a probe file can be made in ``folder``; the probe is removed."""
    probe = folder / f"{names.TMP_PREFIX}{stem}-{os.getpid()}"
    try:
        probe.open("xb").close()
    except OSError as err:
        raise UsageError(f"{where}: cannot write in {folder} ({err.strerror or err}); choose "
                         f"another {option}") from None
    probe.unlink(missing_ok=True)


def write_output(path: Path, write: Callable[[Path], object], option: str = "-o",
                 example: str = "") -> Path:
    """``check_output_file``, then ``replace_file``; an ``OSError`` of the writing (a full
    disk, say) becomes a ``UsageError`` naming ``path``. The temporary file never stays."""
    check_output_file(path, option, example)
    try:
        replace_file(path, write)
    except OSError as err:
        raise UsageError(f"{option} {path}: cannot be written ({err.strerror or err})") from err
    return path


def replace_folder(tmp: Path, final: Path) -> None:
    """Move the finished ``tmp`` folder to ``final``, replacing an earlier one there."""
    old = final.with_name(f"{names.TMP_PREFIX}{final.name}-old-{os.getpid()}")
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    if old.exists():
        shutil.rmtree(old)
