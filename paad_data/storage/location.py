"""Telling a URL from a local path, and the few string operations on URLs that commands
need. A location is a ``Path`` (local) or a ``str`` URL; ``file://`` URLs become paths."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote, urlsplit, urlunsplit

Location = Path | str

_URL = re.compile(r"^([a-zA-Z][a-zA-Z0-9+.-]*)://")
# Schemes read-only by nature: recordings may come from them, nothing is written there.
READ_ONLY_SCHEMES = frozenset({"http", "https"})


def scheme_of(text: str) -> str:
    """The URL scheme of ``text`` in lower case, or "" for a local path."""
    match = _URL.match(text)
    return match.group(1).lower() if match else ""


def as_location(given: str | Path) -> Location:
    """A command-line value as a location: a URL stays a ``str``; ``file://`` URLs and
    plain paths become a ``Path``."""
    if isinstance(given, Path):
        return given
    scheme = scheme_of(given)
    if not scheme:
        return Path(given)
    if scheme == "file":
        return Path(unquote(urlsplit(given).path))
    return given


def is_url(location: object) -> bool:
    """True for a URL of a store other than the local disk."""
    return isinstance(location, str) and bool(scheme_of(location)) and \
        scheme_of(location) != "file"


def redact(url: str) -> str:
    """``url`` without user, password or query (where signed URLs carry their secrets)."""
    parts = urlsplit(url)
    host = parts.hostname or ""
    if parts.port:
        host = f"{host}:{parts.port}"
    return urlunsplit((parts.scheme, host, parts.path, "", ""))


def join(url: str, *parts: str) -> str:
    """``url`` with ``parts`` appended, one ``/`` between each."""
    out = url.rstrip("/")
    for part in parts:
        out = f"{out}/{part.strip('/')}"
    return out


def basename(url: str) -> str:
    """The last path element of a URL (a folder's name without its trailing ``/``)."""
    return urlsplit(url).path.rstrip("/").rsplit("/", 1)[-1]


def parent(url: str) -> str:
    """The URL one level up."""
    return url.rstrip("/").rsplit("/", 1)[0]


def text(location: Location) -> str:
    """A location as the user wrote it (URLs redacted), for messages."""
    return redact(location) if isinstance(location, str) else str(location)


def default_output(beside: str, name: str) -> str | None:
    """For an input at a URL, the URL of ``name`` beside it (a report folder written next
    to a checkpoint); None for a local input, whose command has its own default."""
    if not is_url(beside):
        return None
    stem = name.rsplit(".", 1)[0] if name.endswith(".parquet") else name
    return join(parent(beside), stem)
