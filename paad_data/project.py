"""Where the dataset lives when a command is not given one: ``paad.toml``'s ``[dataset]
dir`` (relative to the folder holding paad.toml), else ``./dataset``. Every command finds
it through ``dataset_dir``."""

from __future__ import annotations

import tomllib
from pathlib import Path

from paad_data import names
from paad_data.errors import ConfigError


def default_dataset_dir(cwd: Path | None = None) -> Path:
    """The dataset folder of the project in ``cwd`` (the current folder by default)."""
    here = Path.cwd() if cwd is None else cwd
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
            return here / folder
    return here / names.DEFAULT_DATASET_DIR


def dataset_dir(given: Path | None, cwd: Path | None = None) -> Path:
    """The dataset a command works on: ``given`` where the user named one, else the
    project's (``default_dataset_dir``)."""
    return given if given is not None else default_dataset_dir(cwd)
