"""Message type resolution: from the recording, then --msg-dir folders, then schemas/msg.

Types are resolved lazily, per requested topic, so a recording with an unknown custom type
still opens (``info`` works) and fails only when that topic's messages are asked for.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, NoReturn

from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg
from rosbags.typesys import get_typestore as _get_typestore

from paad_data.errors import MessageTypeError
from paad_data.resources import packaged_msg_definitions

log = logging.getLogger(__name__)

# ROS1 and CDR serialisations; each picks the matching built-in store of standard types.
ENC_ROS1 = "ros1"
ENC_CDR = "cdr"
# Schema encodings of ROS message definitions (MCAP's well-known names).
ROS_SCHEMA_ENCODINGS = ("ros1msg", "ros2msg", "ros2idl")
_IDL_SEP = "=" * 80 + "\n"
_KINDS = ("msg", "srv", "action")

Typesdict = dict[str, Any]


def normalize_msgtype(name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name`` (as rosbags names types)."""
    path = PurePosixPath(name.strip())
    if path.parent.name not in _KINDS:
        path = path.parent / "msg" / path.name
    return str(path)


@dataclass(frozen=True)
class Definition:
    """A message definition carried by a recording: ``fmt`` is "msg" or "idl"."""

    text: str
    fmt: str = "msg"


def parse_definition(msgtype: str, definition: Definition) -> Typesdict:
    """Parse a recording's definition text into a rosbags types dict (with its deps)."""
    if definition.fmt == "idl":
        typs: Typesdict = {}
        if definition.text.startswith(f"{_IDL_SEP}IDL: "):
            for part in definition.text.split(_IDL_SEP)[1:]:
                _, idl = part.split("\n", 1)
                typs.update(get_types_from_idl(idl))
        else:
            typs.update(get_types_from_idl(definition.text))
        return typs
    return dict(get_types_from_msg(definition.text, msgtype))


def _fields(fielddef: Any) -> list[tuple[str, Any]]:
    """A type's fields, compared as rosbags compares them (names case-insensitive)."""
    return [(name.lower(), desc) for name, desc in fielddef[1]]


def _referenced(fields: Sequence[tuple[str, Any]]) -> Iterator[str]:
    """Names of the message types that ``fields`` refer to (nested arrays included)."""
    for _, desc in fields:
        node = desc
        while node[0] in (3, 4):  # ARRAY, SEQUENCE: ((nodetype, details), count)
            node = node[1][0]
        if node[0] == 2:  # NAME
            yield str(node[1])


def scan_msg_dirs(msg_dirs: Sequence[Path]) -> dict[str, Path]:
    """``{"pkg/msg/Name": file}`` for every ``.msg`` under each folder.

    ``pkg/msg/Name.msg`` gives package ``pkg``; a flat folder of ``Name.msg`` files takes
    the folder's own name as the package. The first folder that defines a type wins.
    """
    found: dict[str, Path] = {}
    for root in msg_dirs:
        if not root.is_dir():
            raise MessageTypeError(f"{root}: --msg-dir is not a folder of .msg files")
        for file in sorted(root.rglob("*.msg")):
            parent = file.parent
            if parent.name in _KINDS:
                pkg, kind = parent.parent.name, parent.name
            else:
                pkg, kind = parent.name, "msg"
            if pkg:
                found.setdefault(f"{pkg}/{kind}/{file.stem}", file)
    return found


class TypeResolver:
    """Builds rosbags typestores for a recording's topics from the sources in order."""

    def __init__(self, path: Path, encoding: str, msg_dirs: Sequence[Path] = ()) -> None:
        self._path = path
        self._encoding = encoding
        self._msg_dirs = tuple(msg_dirs)
        self._dir_files = scan_msg_dirs(self._msg_dirs)
        self._packaged = packaged_msg_definitions()
        builtin = Stores.ROS1_NOETIC if encoding == ENC_ROS1 else Stores.LATEST
        self._builtin = _get_typestore(builtin).fielddefs
        self._stores: dict[str, Any] = {}
        self._shared = _get_typestore(Stores.EMPTY)
        self._pool_cache: dict[str, Typesdict] = {}

    def sources_text(self) -> str:
        """Where definitions were looked for, for error messages."""
        dirs = ", ".join(str(d) for d in self._msg_dirs) or "none given"
        return f"the recording, --msg-dir folders ({dirs}), paad-data's schemas/msg, " \
            f"rosbags' built-in standard types"

    def _from_pool(self, msgtype: str) -> Typesdict | None:
        """One type from --msg-dir (the user's definitions win), then schemas/msg, then
        rosbags' standard types."""
        if msgtype in self._pool_cache:
            return self._pool_cache[msgtype]
        typs: Typesdict | None = None
        if msgtype in self._dir_files:
            file = self._dir_files[msgtype]
            try:
                text = file.read_text(encoding="utf-8")
                typs = dict(get_types_from_msg(text, msgtype))
            except (OSError, UnicodeDecodeError, TypesysError) as err:
                raise MessageTypeError(
                    f"{file}: cannot parse {msgtype}: {' '.join(str(err).split())}") from err
        elif msgtype in self._packaged:
            typs = dict(get_types_from_msg(self._packaged[msgtype], msgtype))
        elif msgtype in self._builtin:
            typs = {msgtype: self._builtin[msgtype]}
        if typs is not None:
            self._pool_cache[msgtype] = typs
        return typs

    def typestore(self, msgtype: str, topic: str, definition: Definition | None) -> Any:
        """A typestore that can decode ``msgtype``; MessageTypeError names what is missing."""
        key = msgtype + "\0" + (hashlib.sha256(definition.text.encode()).hexdigest()
                                if definition and definition.text.strip() else "")
        if key in self._stores:
            return self._stores[key]
        typs: Typesdict = {}
        if definition is not None and definition.text.strip():
            try:
                typs = parse_definition(msgtype, definition)
            except (TypesysError, ValueError, KeyError, IndexError) as err:
                log.warning("%s: %s on %s: its stored definition does not parse (%s); "
                            "looking elsewhere", self._path, msgtype, topic, err)
                typs = {}
        if msgtype not in typs:
            typs = dict(typs)
            pooled = self._from_pool(msgtype)
            if pooled is not None:
                typs.update({k: v for k, v in pooled.items() if k not in typs})
        self._close_over(typs, msgtype, topic)
        # One store for the recording while definitions agree (code generation is the
        # slow part of registering); a topic whose types conflict gets its own.
        have = self._shared.fielddefs
        clash = any(name in have and _fields(have[name]) != _fields(typs[name]) for name in typs)
        store = _get_typestore(Stores.EMPTY) if clash else self._shared
        new = typs if clash else {k: v for k, v in typs.items() if k not in have}
        try:
            if new:
                store.register(new)
        except (TypesysError, SyntaxError, ValueError) as err:
            raise MessageTypeError(
                f"{self._path}: topic {topic}: cannot build type {msgtype}: "
                f"{' '.join(str(err).split())}") from err
        self._stores[key] = store
        return store

    def _close_over(self, typs: Typesdict, msgtype: str, topic: str) -> None:
        """Add every type that ``typs`` refers to, or raise naming the first missing one."""
        todo = [msgtype]
        seen: set[str] = set()
        while todo:
            name = todo.pop()
            if name in seen:
                continue
            seen.add(name)
            if name not in typs:
                pooled = self._from_pool(name)
                if pooled is None:
                    self._missing(name, msgtype, topic)
                typs.update({k: v for k, v in pooled.items() if k not in typs})
            todo.extend(_referenced(typs[name][1]))

    def _missing(self, name: str, msgtype: str, topic: str) -> NoReturn:
        pkg, kind, short = [*name.split("/", 2), "", ""][:3]
        within = "" if name == msgtype else f" (used by {msgtype})"
        raise MessageTypeError(
            f"{self._path}: topic {topic}: no definition of message type {name}{within}; "
            f"looked in {self.sources_text()}; add one with --msg-dir DIR holding "
            f"DIR/{pkg}/{kind}/{short}.msg"
        )

