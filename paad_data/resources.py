"""Files shipped with the package (``schemas/``), found through importlib.resources."""

from __future__ import annotations

import json
from importlib import resources
from importlib.resources.abc import Traversable
from typing import Any


def schemas_root() -> Traversable:
    """The packaged ``schemas/`` folder (works from a wheel and from a source checkout)."""
    return resources.files("paad_data.schemas")


def load_json_schema(name: str) -> dict[str, Any]:
    """Load ``schemas/<name>`` as a dict."""
    text = schemas_root().joinpath(name).read_text(encoding="utf-8")
    data: dict[str, Any] = json.loads(text)
    return data


def packaged_msg_definitions() -> dict[str, str]:
    """Message definitions shipped in ``schemas/msg``: ``{"pkg/msg/Name": text}``."""
    found: dict[str, str] = {}
    msg_root = schemas_root().joinpath("msg")
    for pkg in msg_root.iterdir():
        if not pkg.is_dir():
            continue
        msg_dir = pkg.joinpath("msg")
        if not msg_dir.is_dir():
            continue
        for entry in msg_dir.iterdir():
            if entry.name.endswith(".msg"):
                found[f"{pkg.name}/msg/{entry.name[:-4]}"] = entry.read_text(encoding="utf-8")
    return found
