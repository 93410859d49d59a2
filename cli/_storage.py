"""The command's resolver of URLs (``s3://``, ``gs://``, ...) to local paths: datasets,
split files, run folders and recordings are pulled or staged, and outputs uploaded, by
``paad_data.storage.session.Locations``; its scratch copies go when the command ends."""

from __future__ import annotations

import importlib
import re
from pathlib import Path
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
    _sessions.append(where)
    return where


_sessions: list[Locations] = []  # this process's, for the messages of their errors


def shown_text(text: str) -> str:
    """``text`` with the local copies of the command's URLs named by those URLs (an error
    raised on the copy names what the user gave); the copies are gone by then."""
    for where in _sessions:
        text = where.shown_text(text)
    return text


def local_only(value: Path | str | None, option: str) -> Path | None:
    """``value`` as a local path; a UsageError where it is a URL (``s3://...``; typer's
    ``Path`` folds its ``//`` to ``s3:/...``), for the options that write only locally."""
    from paad_data.errors import UsageError
    from paad_data.storage.location import redact

    if value is None:
        return None
    text = str(value)
    if _URL_LIKE.match(text) and not text.lower().startswith("file:"):
        url = _URL_LIKE.sub(lambda m: f"{m.group(1)}://", text, count=1)
        raise UsageError(f"{option} {redact(url)}: takes a local path, not a URL (write it "
                         "locally, then copy it with the store's own tools)")
    return Path(value)


# A scheme then ``:/`` (``s3://b/k``, or ``s3:/b/k`` once a Path folded it); two letters at
# least, so that a Windows drive (``C:/``) is a path.
_URL_LIKE = re.compile(r"^([a-zA-Z][a-zA-Z0-9+.-]+):/+")
