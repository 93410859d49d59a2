"""The command's resolver of URLs (``s3://``, ``gs://``, ...) to local paths: datasets,
split files, run folders and recordings are pulled or staged, and outputs uploaded, by
``paad_data.storage.session.Locations``; its scratch copies go when the command ends."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from paad_data.storage.session import Locations

# typer 0.2x runs on its own copy of click (``typer._click``); earlier ones on click.
_CLICKS = ("typer._click.globals", "click")


def _context() -> Any:
    for name in _CLICKS:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        ctx = module.get_current_context(silent=True)
        if ctx is not None:
            return ctx
    raise RuntimeError("no command is running (cli._storage.session outside a command)")


def session() -> Locations:
    """A ``Locations`` closed (outputs uploaded, scratch removed) when the command ends."""
    from paad_data.storage.session import Locations

    where: Locations = _context().with_resource(Locations())
    return where
