"""Where the dataset lives when a command is not given one: ``paad.toml``'s ``[dataset]
dir`` (relative to the folder holding paad.toml), else ``./dataset``. Every command finds
it through ``dataset_dir``."""

from __future__ import annotations

import tomllib
from pathlib import Path

from paad_data import names
from paad_data.errors import ConfigError
from paad_data.storage.location import Location, as_location, is_url


def _configured(here: Path) -> str | None:
    """``[dataset] dir`` of the paad.toml in ``here``, as written; None without one."""
    project = here / names.PROJECT_CONFIG_FILE
    if project.is_file():
        try:
            data = tomllib.loads(project.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{project}: not valid TOML: {err}") from None
        section = data.get("dataset", {})
        folder = section.get("dir") if isinstance(section, dict) else None
        if folder is not None:
            if not isinstance(folder, str) or not folder:
                raise ConfigError(f"{project}: [dataset] dir must be a folder name")
            return folder
    return None


def default_dataset_dir(cwd: Path | None = None) -> Path:
    """The dataset folder of the project in ``cwd`` (the current folder by default)."""
    here = Path.cwd() if cwd is None else cwd
    folder = _configured(here)
    return here / (folder if folder is not None else names.DEFAULT_DATASET_DIR)


def dataset_dir(given: Path | None, cwd: Path | None = None) -> Path:
    """The dataset a command works on: ``given`` where the user named one, else the
    project's (``default_dataset_dir``)."""
    return given if given is not None else default_dataset_dir(cwd)


def dataset_location(given: str | Path | None, cwd: Path | None = None) -> Location:
    """``dataset_dir`` for commands that also take a URL (``s3://bucket/prefix``, ...),
    given or as paad.toml's ``[dataset] dir``: a URL stays a ``str``."""
    if given is not None:
        return as_location(given)
    here = Path.cwd() if cwd is None else cwd
    folder = _configured(here)
    if folder is not None and is_url(as_location(folder)):
        return folder
    return default_dataset_dir(here)
