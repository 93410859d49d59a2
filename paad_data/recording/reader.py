"""What every back end shares: type resolution, decoding, error wrapping, count checks.

A back end supplies its summary (``_info``), each topic's type and stored definition, and
raw messages in receive-time order; this class turns them into decoded ``Message``s.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

from paad_data.errors import PaadError, RecordingError, TopicError
from paad_data.recording.base import Message, RecordingInfo, TopicInfo
from paad_data.recording.types import ENC_ROS1, Definition, TypeResolver

log = logging.getLogger(__name__)


def describe(err: BaseException) -> str:
    """A library exception as a short single line, for our own error messages."""
    text = " ".join(str(err).split())
    if len(text) > 160:
        text = text[:157] + "..."
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


class RawMessage(NamedTuple):
    """One undecoded message from a back end."""

    topic: str
    log_time_ns: int
    data: bytes | memoryview


class TopicSpec(NamedTuple):
    """What a back end knows about one topic before decoding anything."""

    msgtype: str
    msg_count: int
    definition: Definition | None
    encoding: str  # ENC_ROS1 or ENC_CDR; anything else cannot be decoded


class RecordingReader:
    """Base of the back ends: implements the ``Recording`` protocol over ``_raw``."""

    format_name = ""
    encoding = ENC_ROS1

    def __init__(self, path: Path, msg_dirs: Sequence[Path] = ()) -> None:
        self.path = path
        self._msg_dirs = tuple(msg_dirs)
        self._specs: dict[str, TopicSpec] = {}
        self._start_ns = 0
        self._end_ns = 0
        self._warnings: list[str] = []
        self._resolver: TypeResolver | None = None
        self._cleanups: list[Callable[[], None]] = []

    # -- to implement -------------------------------------------------------------------
    def _raw(self, topics: Collection[str]) -> Iterator[RawMessage]:
        raise NotImplementedError

    def _close(self) -> None:
        """Release what the back end holds open."""

    def close(self) -> None:
        """Release files and remove temporary copies."""
        self._close()
        while self._cleanups:
            self._cleanups.pop()()

    def add_cleanup(self, action: Callable[[], None]) -> None:
        """Run ``action`` on close (e.g. remove decompressed copies)."""
        self._cleanups.append(action)

    # -- the protocol -------------------------------------------------------------------
    @property
    def info(self) -> RecordingInfo:
        topics = {
            name: TopicInfo(name=name, msgtype=spec.msgtype, count=spec.msg_count)
            for name, spec in sorted(self._specs.items())
        }
        count = sum(t.count for t in topics.values())
        start, end = (self._start_ns, self._end_ns) if count else (0, 0)
        return RecordingInfo(
            path=self.path, format=self.format_name, topics=topics, start_ns=start,
            end_ns=end, message_count=count, warnings=tuple(self._warnings),
        )

    def __enter__(self) -> RecordingReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def warn(self, text: str) -> None:
        """Record a problem that did not stop reading (shown in ``info.warnings``)."""
        if text not in self._warnings:
            log.warning("%s: %s", self.path, text)
            self._warnings.append(text)

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        """Decoded messages of ``topics`` in receive-time order, streamed."""
        wanted = list(dict.fromkeys(topics))
        missing = [t for t in wanted if t not in self._specs]
        if missing:
            present = ", ".join(f"{n} ({s.msgtype})" for n, s in sorted(self._specs.items()))
            raise TopicError(
                f"{self.path}: no topic {', '.join(missing)}; topics present: "
                f"{present or 'none'}"
            )
        stores = {t: self._store_for(t) for t in wanted}
        return self._decoded(wanted, stores)

    # -- internals ----------------------------------------------------------------------
    def _store_for(self, topic: str) -> Any:
        spec = self._specs[topic]
        if spec.encoding not in ("ros1", "cdr"):
            raise RecordingError(
                f"{self.path}: topic {topic}: serialization format {spec.encoding!r} "
                f"cannot be decoded (only ros1 and cdr are supported)"
            )
        if self._resolver is None:
            self._resolver = TypeResolver(self.path, spec.encoding, self._msg_dirs)
        return self._resolver.typestore(spec.msgtype, topic, spec.definition)

    def _decoded(self, wanted: list[str], stores: dict[str, Any]) -> Iterator[Message]:
        yielded = dict.fromkeys(wanted, 0)
        skipped = dict.fromkeys(wanted, 0)
        raw_iter = self._raw(wanted)
        while True:
            try:
                item = next(raw_iter)
            except StopIteration:
                break
            except PaadError:
                raise
            except Exception as err:  # any library failure on damaged input
                raise RecordingError(
                    f"{self.path}: cannot read further ({describe(err)}); "
                    f"{sum(yielded.values())} messages were read before it"
                ) from err
            spec = self._specs[item.topic]
            store = stores[item.topic]
            try:
                if spec.encoding == ENC_ROS1:
                    msg = store.deserialize_ros1(item.data, spec.msgtype)
                else:
                    msg = store.deserialize_cdr(item.data, spec.msgtype)
            except Exception as err:  # damaged bytes or a wrong definition
                if yielded[item.topic] == 0:
                    raise RecordingError(
                        f"{self.path}: topic {item.topic} at {item.log_time_ns} ns: cannot "
                        f"decode {spec.msgtype} ({describe(err)}); check its "
                        f"definition (--msg-dir)"
                    ) from err
                skipped[item.topic] += 1
                continue
            yielded[item.topic] += 1
            yield Message(item.topic, item.log_time_ns, msg)
        self._after(yielded, skipped)

    def _after(self, yielded: dict[str, int], skipped: dict[str, int]) -> None:
        for topic, n in skipped.items():
            if n:
                self.warn(f"undecodable: skipped {n} damaged messages on {topic}")
        for topic, n in yielded.items():
            expected = self._specs[topic].msg_count
            if n + skipped[topic] < expected:
                raise RecordingError(
                    f"{self.path}: topic {topic}: the recording lists {expected} messages "
                    f"but only {n + skipped[topic]} could be read; the file may be damaged"
                )
            if n + skipped[topic] > expected:
                self._specs[topic] = self._specs[topic]._replace(msg_count=n + skipped[topic])


def with_warning(info: RecordingInfo, text: str) -> RecordingInfo:
    """``info`` with one more warning."""
    return replace(info, warnings=(*info.warnings, text))
