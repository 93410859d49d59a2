"""Timing health of every topic of a recording, for ``inspect`` where extraction cannot
run (the four roles are not all there): rate, gaps, latency, stamps that go backwards or
jump, duplicates. Stamps are read from the bytes of messages with a standard header; a
message without one is timed by its receive time."""

from __future__ import annotations

from typing import Any

import numpy as np

from paad_data.config import HealthConfig
from paad_data.errors import PaadError
from paad_data.health import analyse
from paad_data.recording.base import Recording
from paad_data.recording.raw import raw_header_stamp_ns


def topic_timing(rec: Recording, config: HealthConfig) -> dict[str, Any]:
    """A health report over every topic (``streams`` by topic name, and ``findings``)."""
    logs: dict[str, tuple[list[int], list[int]]] = {}
    readable, skipped = _readable_topics(rec)
    for raw in rec.raw_messages(readable) if readable else ():
        stamps, receives = logs.setdefault(raw.topic, ([], []))
        header_ns = raw_header_stamp_ns(raw) if raw.header else None
        stamps.append(header_ns or 0)
        receives.append(raw.log_time_ns)
    streams: dict[str, Any] = {}
    findings: list[dict[str, Any]] = []
    for topic, (stamps, receives) in logs.items():
        stamp = np.asarray(stamps, dtype=np.int64)
        receive = np.asarray(receives, dtype=np.int64)
        time = np.where(stamp != 0, stamp, receive)
        # A time equal to the one before is a duplicate, as extraction counts it.
        dup = np.zeros(len(time), bool)
        dup[1:] = time[1:] == time[:-1]
        stats, found = analyse.stream_report(topic, stamp, receive, np.where(dup, -1, time),
                                             config)
        streams[topic] = stats
        findings += found
    findings, omitted = analyse.limit(findings)
    return {"version": analyse.HEALTH_VERSION, "scope": "topics", "streams": streams,
            "skipped_topics": skipped,
            "ticks": {"n_ticks": 0, "roles": {}}, "dropped_ticks": [],
            "findings": findings, "omitted": omitted}


def _readable_topics(rec: Recording) -> tuple[list[str], dict[str, str]]:
    """The topics whose messages can be read (a type found, a known encoding), and why
    each of the others cannot. A topic is refused when it is first read, so each one is
    tried on its own first message."""
    ok, skipped = [], {}
    for topic, info in rec.info.topics.items():
        if not info.count:
            continue
        try:
            next(iter(rec.raw_messages([topic])), None)
        except PaadError as err:
            skipped[topic] = str(err).split(": ", 1)[-1]
            continue
        ok.append(topic)
    return ok, skipped
