"""Which time a message gets: its header stamp, or its receive time where that is safer.

A zero stamp uses the receive time. A topic whose stamps go backwards or sit more than
``jump_ns`` off the receive time falls back to receive time from that message on (the
clock is not trustworthy). A message with the same time as the topic's previous one is a
duplicate and is skipped.
"""

from __future__ import annotations

from typing import Literal

DEFAULT_JUMP_NS = 1_000_000_000

FallbackReason = Literal["stamp_backwards", "stamp_jump"]


class StampTracker:
    """The time of each message of one topic, fed in receive order."""

    def __init__(self, source: Literal["header", "receive"], jump_ns: int = DEFAULT_JUMP_NS):
        self.use_header = source == "header"
        self.jump_ns = jump_ns
        self.fallback: FallbackReason | None = None
        self.fallback_at_ns = 0
        self._last_header = 0
        self._last_time: int | None = None

    def time_ns(self, header_ns: int, receive_ns: int) -> int | None:
        """The message's time, or None when it duplicates the previous message's time."""
        time = receive_ns
        if self.use_header and header_ns != 0:
            if abs(header_ns - receive_ns) > self.jump_ns:
                self._fall_back("stamp_jump", receive_ns)
            elif header_ns < self._last_header:
                self._fall_back("stamp_backwards", receive_ns)
            else:
                time = header_ns
                self._last_header = header_ns
        if time == self._last_time:
            return None
        self._last_time = time
        return time

    def _fall_back(self, reason: FallbackReason, receive_ns: int) -> None:
        self.use_header = False
        self.fallback = reason
        self.fallback_at_ns = receive_ns
