"""What every back end shares: type resolution, decoding, error wrapping, count checks.

A back end supplies its summary (``_info``), each topic's type and stored definition, and
raw messages in receive-time order; this class checks and labels them (``raw_messages``),
decodes them one by one (``decode``), and streams decoded ``Message``s over both.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable, Collection, Iterator, Sequence
from contextvars import ContextVar
from pathlib import Path
from typing import Any, NamedTuple

from paad_data.errors import PaadError, RecordingError, TopicError
from paad_data.recording.base import Message, RawMessage, RecordingInfo, TopicInfo
from paad_data.recording.types import (
    ENC_CDR,
    ENC_ROS1,
    ROS_SCHEMA_ENCODINGS,
    Definition,
    TypeResolver,
)

log = logging.getLogger(__name__)


def describe(err: BaseException) -> str:
    """A library exception as a short single line, for our own error messages."""
    text = " ".join(str(err).split())
    if len(text) > 160:
        text = text[:157] + "..."
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


# Set where the caller reports the readers' warnings itself (inspect's report): logging
# them as well would print each twice (or more: inspect opens a recording more than once).
_REPORTED: ContextVar[bool] = ContextVar("paad_warnings_reported", default=False)


@contextlib.contextmanager
def warnings_reported() -> Iterator[None]:
    """Within: the readers' warnings go to ``info.warnings`` only (logged at DEBUG)."""
    token = _REPORTED.set(True)
    try:
        yield
    finally:
        _REPORTED.reset(token)


class TopicSpec(NamedTuple):
    """What a back end knows about one topic before decoding anything."""

    msgtype: str
    msg_count: int
    definition: Definition | None
    encoding: str  # the message encoding: ENC_ROS1 or ENC_CDR can be decoded, no other
    schema_encoding: str = ""  # how the definition is written ("ros2msg", ...), "" if none


class RecordingReader:
    """Base of the back ends: implements the ``Recording`` protocol over ``_raw``."""

    format_name = ""
    profile = ""  # an MCAP header's profile; "" for other formats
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
        self._topic_stores: dict[str, Any] = {}
        self._decoded_ok: dict[str, bool] = {}
        self._skipped: dict[str, int] = {}
        # Messages in damaged chunks (a CRC that fails, data that do not decompress):
        # found while opening (never counted in the specs), or while reading (counted in
        # the specs, so the count check expects fewer); per topic.
        self._lost_open: dict[str, int] = {}
        self._unknown_open = 0  # damaged chunks found while opening, count unknown
        self._lost: dict[str, int] = {}
        self._unknown = 0  # damaged chunks found while reading, count unknown
        self._lock = threading.Lock()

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
            name: TopicInfo(name=name, msgtype=spec.msgtype, count=spec.msg_count,
                            message_encoding=spec.encoding,
                            schema_encoding=spec.schema_encoding)
            for name, spec in sorted(self._specs.items())
        }
        count = sum(t.count for t in topics.values())
        start, end = (self._start_ns, self._end_ns) if count else (0, 0)
        return RecordingInfo(
            path=self.path, format=self.format_name, topics=topics, start_ns=start,
            end_ns=end, message_count=count, warnings=tuple(self._warnings) + tuple(
                f"undecodable: skipped {n} damaged messages on {topic}"
                for topic, n in sorted(self._skipped.items()) if n),
            profile=self.profile,
        )

    def __enter__(self) -> RecordingReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def warn(self, text: str) -> None:
        """Record a problem that did not stop reading (shown in ``info.warnings``); logged
        as a warning too, unless the caller reports them (``warnings_reported``)."""
        if text not in self._warnings:
            level = logging.DEBUG if _REPORTED.get() else logging.WARNING
            log.log(level, "%s: %s", self.path, text)
            self._warnings.append(text)

    def lose(self, text: str, counts: dict[str, int] | None, *, listed: bool) -> None:
        """Skip a damaged chunk: warn (``text``) and count its messages per topic (None:
        unknown). ``listed``: the recording's counts include them (found while reading)."""
        self.warn(text)
        if listed and counts is None:
            self._unknown += 1
        elif counts is None:
            self._unknown_open += 1
        else:
            lost = self._lost if listed else self._lost_open
            for topic, n in counts.items():
                lost[topic] = lost.get(topic, 0) + n

    def damaged_skips(self, topics: Collection[str]) -> int:
        """Messages of ``topics`` skipped in damaged chunks, after a pass over them (a
        chunk found damaged while opening whose count is unknown counts 1)."""
        return (sum(self._lost.get(t, 0) + self._lost_open.get(t, 0) for t in topics)
                + self._unknown_open)

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        """Decoded messages of ``topics`` in receive-time order, streamed (damaged ones
        skipped and counted)."""
        return self._decoded(self.raw_messages(topics))

    def raw_messages(self, topics: Collection[str]) -> Iterator[RawMessage]:
        """Undecoded messages of ``topics`` in receive-time order, streamed.

        Resolves the topics' types first (raising for a missing topic or type); after the
        last message, checks that as many were read as the recording lists.
        """
        wanted = list(dict.fromkeys(topics))
        missing = [t for t in wanted if t not in self._specs]
        if missing:
            present = ", ".join(f"{n} ({s.msgtype})" for n, s in sorted(self._specs.items()))
            raise TopicError(
                f"{self.path}: no topic {', '.join(missing)}; topics present: "
                f"{present or 'none'}"
            )
        extras: dict[str, tuple[str, str, bool]] = {}
        for topic in wanted:
            spec = self._specs[topic]
            store = self._topic_store(topic)
            extras[topic] = (spec.msgtype, spec.encoding,
                             has_standard_header(store, spec.msgtype, spec.encoding))
        return self._raw_checked(wanted, extras)

    def decode(self, raw: RawMessage) -> Any:
        """``raw`` deserialised, or None for damaged bytes (counted, see ``info.warnings``).

        A topic none of whose messages has decoded yet raises RecordingError instead: the
        definition is wrong more likely than the message. Thread-safe.
        """
        topic = raw.topic
        spec = self._specs[topic]
        store = self._topic_store(topic)
        with self._lock:
            try:
                if spec.encoding == ENC_ROS1:
                    msg = store.deserialize_ros1(raw.data, spec.msgtype)
                else:
                    msg = store.deserialize_cdr(raw.data, spec.msgtype)
            except Exception as err:  # damaged bytes or a wrong definition
                if not self._decoded_ok.get(topic):
                    raise RecordingError(
                        f"{self.path}: topic {topic} at {raw.log_time_ns} ns: cannot "
                        f"decode {spec.msgtype} ({describe(err)}); check its "
                        f"definition (--msg-dir)"
                    ) from err
                if not self._skipped.get(topic):
                    log.warning("%s: topic %s at %d ns: damaged message skipped (%s)",
                                self.path, topic, raw.log_time_ns, describe(err))
                self._skipped[topic] = self._skipped.get(topic, 0) + 1
                return None
            self._decoded_ok[topic] = True
        return msg

    def definition(self, topic: str) -> tuple[str, str, str]:
        """``(msgtype, encoding, text)`` of a topic: its type, its serialisation (ros1 or
        cdr) and its full definition with its dependencies, in the ``.msg`` form of that ROS
        version (what MCAP's ``ros1msg`` and ``ros2msg`` schemas hold), as resolved for
        decoding. Used to copy a topic's raw messages into another file."""
        if topic not in self._specs:
            raise TopicError(f"{self.path}: no topic {topic}")
        spec = self._specs[topic]
        store = self._topic_store(topic)
        version = 1 if spec.encoding == ENC_ROS1 else 2
        text, _ = store.generate_msgdef(spec.msgtype, ros_version=version)
        return spec.msgtype, spec.encoding, str(text)

    # -- internals ----------------------------------------------------------------------
    def _topic_store(self, topic: str) -> Any:
        store = self._topic_stores.get(topic)
        if store is None:
            store = self._topic_stores[topic] = self._store_for(topic)
        return store

    def _store_for(self, topic: str) -> Any:
        spec = self._specs[topic]
        check_decodable(self.path, topic, spec)
        if self._resolver is None:
            self._resolver = TypeResolver(self.path, spec.encoding, self._msg_dirs)
        return self._resolver.typestore(spec.msgtype, topic, spec.definition)

    def _decoded(self, raws: Iterator[RawMessage]) -> Iterator[Message]:
        decode = self.decode
        for raw in raws:
            msg = decode(raw)
            if msg is not None:
                yield Message(raw.topic, raw.log_time_ns, msg)

    def _raw_checked(self, wanted: list[str], extras: dict[str, tuple[str, str, bool]]
                     ) -> Iterator[RawMessage]:
        counts = dict.fromkeys(wanted, 0)
        self._lost, self._unknown = {}, 0  # this pass's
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
                    f"{sum(counts.values())} messages were read before it"
                ) from err
            topic = item[0]
            counts[topic] += 1
            yield RawMessage(topic, item[1], item[2], *extras[topic])
        self._check_counts(counts)

    def _check_counts(self, counts: dict[str, int]) -> None:
        for topic, n in counts.items():
            expected = self._specs[topic].msg_count - self._lost.get(topic, 0)
            if n < expected and self._unknown:  # what the damaged chunks held
                self._lost[topic] = self._lost.get(topic, 0) + expected - n
                continue
            if n < expected:
                raise RecordingError(
                    f"{self.path}: topic {topic}: the recording lists {expected} messages "
                    f"but only {n} could be read; the file may be damaged"
                )
            if n > expected:  # the back ends check their indexes; never silent if one slips
                self.warn(f"topic {topic}: the recording lists {expected} messages but "
                          f"{n} were read; counts now show what was read")
                self._specs[topic] = self._specs[topic]._replace(msg_count=n)


def check_decodable(path: Path, topic: str, spec: TopicSpec) -> None:
    """Raise RecordingError, naming the encoding, where ``topic`` cannot be decoded: its
    messages are not ROS1 or CDR, its schema is no ROS definition, or it has no type."""
    if spec.encoding not in (ENC_ROS1, ENC_CDR):
        raise RecordingError(
            f"{path}: topic {topic}: message encoding {spec.encoding!r} cannot be decoded "
            f"(only ros1 and cdr are supported)")
    if spec.schema_encoding not in ("", "unknown", *ROS_SCHEMA_ENCODINGS):
        raise RecordingError(
            f"{path}: topic {topic}: schema encoding {spec.schema_encoding!r} cannot be "
            f"decoded (only {', '.join(ROS_SCHEMA_ENCODINGS)} definitions are supported)")
    if not spec.msgtype:
        raise RecordingError(
            f"{path}: topic {topic}: its {spec.encoding} messages have no schema (schema "
            f"id 0), so their type is unknown and they cannot be decoded")


def _shape(fielddefs: Any, typename: str) -> list[tuple[str, str]]:
    """A type's fields as (name, base type or nested type name); nodetype 1 is BASE."""
    return [(name, desc[1][0] if desc[0] == 1 else str(desc[1]))
            for name, desc in fielddefs[typename][1]]


def has_standard_header(store: Any, msgtype: str, encoding: str) -> bool:
    """Whether ``msgtype`` starts with a ``std_msgs/Header`` laid out as ROS defines it
    (ROS1: seq, stamp, frame_id; ROS2: stamp, frame_id; stamp: int32 sec, uint32 nsec)."""
    fielddefs = store.fielddefs
    try:
        first = fielddefs[msgtype][1][0][1]
        if first[0] != 2 or first[1] != "std_msgs/msg/Header":  # nodetype 2 is NAME
            return False
        header = _shape(fielddefs, "std_msgs/msg/Header")
        stamp_type = dict(header).get("stamp", "")
        stamp = _shape(fielddefs, stamp_type)
    except (KeyError, IndexError, TypeError):
        return False
    want = [("seq", "uint32")] if encoding == ENC_ROS1 else []
    want += [("stamp", stamp_type), ("frame_id", "string")]
    return header == want and stamp == [("sec", "int32"), ("nanosec", "uint32")]
