"""Time-ordered streaming over chunks that may overlap in time (pure).

A recording stores messages in chunks; each chunk's time range is known before it is
read. Reading the chunks by start time and holding back only the messages that a later
chunk could still precede gives receive-time order while keeping only overlapping chunks
in memory.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TypeVar

C = TypeVar("C")
T = TypeVar("T")


def merge_chunks(
    chunks: Sequence[tuple[int, C]],
    load: Callable[[C], Iterable[tuple[int, T]]],
) -> Iterator[tuple[int, T]]:
    """Items ``(time_ns, value)`` of all chunks in time order (stable for equal times).

    ``chunks`` are ``(start_ns, chunk)``; every item that ``load(chunk)`` gives must have a
    time >= its chunk's ``start_ns``.
    """
    pending: list[tuple[int, int, T]] = []
    seq = 0
    for start_ns, chunk in sorted(chunks, key=lambda c: c[0]):
        while pending and pending[0][0] < start_ns:
            time_ns, _, value = heapq.heappop(pending)
            yield time_ns, value
        for time_ns, value in load(chunk):
            heapq.heappush(pending, (time_ns, seq, value))
            seq += 1
    while pending:
        time_ns, _, value = heapq.heappop(pending)
        yield time_ns, value
