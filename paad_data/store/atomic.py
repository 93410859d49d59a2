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


def replace_file(target: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` a file beside ``target``, then rename it over ``target``."""
    tmp = target.with_name(f"{names.TMP_PREFIX}{target.name}")
    try:
        write(tmp)
        tmp.replace(target)
    finally:
        tmp.unlink(missing_ok=True)


def replace_folder(tmp: Path, final: Path) -> None:
    """Move the finished ``tmp`` folder to ``final``, replacing an earlier one there."""
    old = final.with_name(f"{names.TMP_PREFIX}{final.name}-old-{os.getpid()}")
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    if old.exists():
        shutil.rmtree(old)
