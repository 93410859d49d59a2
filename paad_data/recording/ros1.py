"""ROS1 ``.bag`` files: through rosbags' indexed reader, or a linear scan when the index
is missing or cut off (a truncated or never-closed bag)."""

from __future__ import annotations

import logging
from collections import OrderedDict
from collections.abc import Collection, Iterator, Sequence
from operator import itemgetter
from pathlib import Path
from typing import Any

from rosbags.rosbag1 import Reader as Ros1Reader

from paad_data.errors import TruncatedRecordingError
from paad_data.recording import ros1_scan as scan
from paad_data.recording.base import DEFINITIONS_LOST, RawMessage, orphan_note
from paad_data.recording.merge import merge_chunks
from paad_data.recording.reader import RecordingReader, TopicSpec, describe
from paad_data.recording.types import ENC_ROS1, Definition, normalize_msgtype

log = logging.getLogger(__name__)


CHUNKS_HELD = 8  # decompressed chunks held while their messages are still to come


class _DamagedChunkError(Exception):
    """A chunk whose data do not decompress (the message says why)."""


def _topic_name(name: str) -> str:
    """The name as rosbags' indexed reader gives it (empty path parts dropped)."""
    lead = "/" if name.startswith("/") else ""
    return lead + "/".join(part for part in name.split("/") if part)


def _check_index(reader: Any) -> None:
    """Raise ValueError where the chunk infos' message counts (what the bag lists) differ
    from the chunks' index entries (what reading yields): a damaged index, so scan."""
    listed: dict[int, int] = {}
    for info in reader.chunk_infos:
        for cid, n in info.connection_counts.items():
            listed[cid] = listed.get(cid, 0) + n
    indexed = {c.id: len(reader.indexes[c.id]) for c in reader.connections}
    if {cid: n for cid, n in listed.items() if n} != {c: n for c, n in indexed.items() if n}:
        raise ValueError("the chunk infos list other message counts than the chunk indexes")


class Ros1Bag(RecordingReader):
    """A ROS1 bag (``#ROSBAG V2.0``)."""

    format_name = "ros1"
    encoding = ENC_ROS1

    def __init__(self, path: Path, msg_dirs: Sequence[Path] = ()) -> None:
        super().__init__(path, msg_dirs)
        self._reader: Any = None
        self._chunks: list[scan.ChunkEntry] = []
        self._conns: dict[int, scan.Connection] = {}
        self._n_damaged = 0  # chunks the scan stepped over
        try:
            self._open_indexed()
        except Exception as err:  # damaged or missing index: scan the records instead
            self._close_reader()
            log.debug("%s: indexed read failed (%s); scanning records", path, err)
            self._open_scanned(describe(err))

    # -- indexed ------------------------------------------------------------------------
    def _open_indexed(self) -> None:
        reader = Ros1Reader(self.path)
        reader.open()
        self._reader = reader
        _check_index(reader)
        starts, ends = [], []
        for name, info in reader.topics.items():
            conns = info.connections
            msgtype = info.msgtype or conns[0].msgtype
            text = next((c.msgdef.data for c in conns if c.msgdef.data.strip()), "")
            self._specs[name] = TopicSpec(
                msgtype=msgtype, msg_count=info.msgcount,
                definition=Definition(text) if text else None, encoding=ENC_ROS1,
                schema_encoding="ros1msg",
            )
        for ci in reader.chunk_infos:
            if sum(ci.connection_counts.values()):
                starts.append(ci.start_time)
                ends.append(ci.end_time - 1)  # rosbags stores end + 1
        self._start_ns = min(starts, default=0)
        self._end_ns = max(ends, default=0)

    def _close_reader(self) -> None:
        if self._reader is not None and self._reader.bio is not None:
            self._reader.close()
        self._reader = None

    # -- scanned ------------------------------------------------------------------------
    def _open_scanned(self, reason: str) -> None:
        size = self.path.stat().st_size
        good_end = 0
        with self.path.open("rb") as src:
            if src.read(len(scan.ROS1_MAGIC)) != scan.ROS1_MAGIC:
                raise TruncatedRecordingError(f"{self.path}: ROS1 bag header is damaged")
            good_end = src.tell()
            while True:
                pos = src.tell()
                try:
                    rec = scan.read_record(src)
                    if rec is None:
                        break
                    self._scan_record(rec, pos, src.tell())
                except (scan.ScanError, ValueError, OSError, EOFError) as err:
                    log.debug("%s: scan stopped at byte %d: %s", self.path, pos, err)
                    break
                good_end = src.tell()
        orphans = self._orphans()
        n_msgs = sum(sum(c.counts.values()) for c in self._chunks)
        lost = size - good_end
        if n_msgs == 0 and lost > 0:
            raise TruncatedRecordingError(
                f"{self.path}: truncated or damaged ({' '.join(reason.split())}); no "
                f"complete message could be recovered from its {size} bytes"
                + orphan_note(orphans, "connections")
            )
        if lost > 0:
            self.warn(f"truncated: the last {lost} bytes ({100 * lost / size:.1f} % of "
                      f"{size}) could not be read; {n_msgs} messages recovered")
        elif "not indexed" in reason.lower():
            self.warn("not indexed (the recording was not closed): read by scanning")
        else:
            every = "" if self._n_damaged or orphans else "all "
            self.warn(f"truncated: its index is cut off or damaged ({' '.join(reason.split())});"
                      f" {every}{n_msgs} messages were read by scanning")
        self._lose_orphans(orphans)
        counts: dict[int, int] = {}
        for chunk in self._chunks:
            for cid, n in chunk.counts.items():
                counts[cid] = counts.get(cid, 0) + n
        by_topic: dict[str, list[scan.Connection]] = {}
        for conn in self._conns.values():
            by_topic.setdefault(_topic_name(conn.topic), []).append(conn)
        for name, conns in by_topic.items():
            text = next((c.definition for c in conns if c.definition.strip()), "")
            self._specs[name] = TopicSpec(
                msgtype=normalize_msgtype(conns[0].msgtype),
                msg_count=sum(counts.get(c.conn_id, 0) for c in conns),
                definition=Definition(text) if text else None, encoding=ENC_ROS1,
                schema_encoding="ros1msg",
            )
        used = [c for c in self._chunks if c.counts]
        self._start_ns = min((c.start_ns for c in used), default=0)
        self._end_ns = max((c.end_ns for c in used), default=0)

    def _orphans(self) -> dict[int, int]:
        """Message counts of connections the scan found no record of (it was in a damaged
        chunk, or the bag lacks it), taken out of the chunks' counts: no topic to read
        them as."""
        orphans: dict[int, int] = {}
        for chunk in self._chunks:
            for cid in [c for c in chunk.counts if c not in self._conns]:
                orphans[cid] = orphans.get(cid, 0) + chunk.counts.pop(cid)
        return orphans

    def _lose_orphans(self, orphans: dict[int, int]) -> None:
        if orphans:
            why = DEFINITIONS_LOST if self._n_damaged else "that the bag never defines"
            self.lose(f"damaged: {self.path.name}: {sum(orphans.values())} messages on "
                      f"connections {', '.join(map(str, sorted(orphans)))} {why} were "
                      "skipped (their topics are unknown)", None, listed=False)

    def _scan_record(self, rec: tuple[dict[str, bytes], bytes], pos: int, end: int) -> None:
        """One top-level record (starting at byte ``pos``, its data ending at ``end``)."""
        fields, data = rec
        op = fields.get("op", b"\xff")[0]
        if op == scan.OP_CONNECTION:
            conn = scan.parse_connection(fields, data)
            self._conns.setdefault(conn.conn_id, conn)
        elif op == scan.OP_CHUNK:
            compression = fields.get("compression", b"none").decode("latin-1")
            if compression not in scan.DECOMPRESS:
                raise scan.ScanError(f"chunk compression {compression!r} is not supported")
            entry = scan.ChunkEntry(end - len(data), len(data), compression, 0, 0)
            times = []
            try:
                raw = scan.DECOMPRESS[compression](data)
                for time_ns, cid, _ in scan.chunk_messages(raw, self._conns):
                    entry.counts[cid] = entry.counts.get(cid, 0) + 1
                    times.append(time_ns)
            except Exception as err:  # whole but damaged: skipped, the scan goes on
                self._n_damaged += 1
                # Named by its record's offset, as the indexed path and MCAP name chunks.
                self.lose(f"damaged chunk: {self.path.name}: the chunk at byte {pos} does "
                          f"not decompress or parse ({describe(err)});"
                          " its messages (how many is unknown) were skipped", None,
                          listed=False)
                return
            if times:
                entry.start_ns, entry.end_ns = min(times), max(times)
            self._chunks.append(entry)

    # -- reading ------------------------------------------------------------------------
    def _raw(self, topics: Collection[str]) -> Iterator[RawMessage]:
        if self._reader is not None:
            yield from self._raw_indexed(topics)
            return
        ids = {c.conn_id for c in self._conns.values() if _topic_name(c.topic) in topics}
        chunks = [(c.start_ns, c) for c in self._chunks if ids & c.counts.keys()]
        with self.path.open("rb") as src:

            def load(chunk: scan.ChunkEntry) -> Iterator[tuple[int, RawMessage]]:
                src.seek(chunk.data_pos)
                raw = scan.DECOMPRESS[chunk.compression](src.read(chunk.data_size))
                for time_ns, cid, data in scan.chunk_messages(raw, self._conns):
                    if cid in ids:
                        topic = _topic_name(self._conns[cid].topic)
                        yield time_ns, RawMessage(topic, time_ns, data)

            for _, item in merge_chunks(chunks, load):
                yield item

    def _raw_indexed(self, topics: Collection[str]) -> Iterator[RawMessage]:
        """The messages of ``topics`` through rosbags' parsed index, in the order of its
        ``messages()`` (receive time; ties in connection order, then index order), read
        straight from each decompressed chunk: the data are views of the chunk's bytes.

        A chunk's records are all located when it is first loaded, before any of its
        messages is given: a chunk that does not decompress, or one of whose indexed
        records does not parse (damaged bytes in an uncompressed chunk; ROS1 has no
        checksum), is skipped whole, warned about and counted, as MCAP's damaged chunks
        are. Chunks that overlap in time (topics written one after the other) are held
        while their messages are still to come, up to ``CHUNKS_HELD`` of them, so that
        the entries alternating between them do not decompress them again and again."""
        reader = self._reader
        entries = [(e.time, e.chunk_pos, e.offset, c.id, c.topic)
                   for c in reader.connections if c.topic in topics
                   for e in reader.indexes[c.id]]
        entries.sort(key=itemgetter(0))  # stable, as rosbags' heapq.merge of sorted lists
        in_chunk: dict[int, list[tuple[int, int]]] = {}
        for _, chunk_pos, offset, conn_id, _ in entries:
            in_chunk.setdefault(chunk_pos, []).append((offset, conn_id))
        pending = {pos: len(items) for pos, items in in_chunk.items()}
        held: OrderedDict[int, memoryview] = OrderedDict()  # decompressed, least recent first
        current = -1
        chunk = memoryview(b"")
        views: dict[int, memoryview] | None = None  # the current chunk's, on its first load
        checked: set[int] = set()
        bad: set[int] = set()
        for time_ns, chunk_pos, offset, conn_id, topic in entries:
            if chunk_pos in bad:
                continue
            if chunk_pos != current:
                views = None
                if chunk_pos in held:
                    held.move_to_end(chunk_pos)
                    chunk = held[chunk_pos]
                else:
                    try:
                        chunk = self._decompressed(chunk_pos)
                        if chunk_pos not in checked:
                            views = {at: scan.message_at(chunk, at, conn)
                                     for at, conn in in_chunk[chunk_pos]}
                    except _DamagedChunkError as err:  # skip the chunk
                        bad.add(chunk_pos)
                        self._lose_chunk(chunk_pos, entries, str(err))
                        continue
                    except scan.ScanError as err:
                        bad.add(chunk_pos)
                        self._lose_chunk(chunk_pos, entries,
                                         f"its records do not parse ({err})")
                        continue
                    checked.add(chunk_pos)
                    held[chunk_pos] = chunk
                    if len(held) > CHUNKS_HELD:
                        held.popitem(last=False)
                current = chunk_pos
            data = views[offset] if views is not None else scan.message_at(chunk, offset,
                                                                             conn_id)
            pending[chunk_pos] -= 1
            if not pending[chunk_pos]:  # its last message: not needed again
                held.pop(chunk_pos, None)
            yield RawMessage(topic, time_ns, data)

    def _decompressed(self, chunk_pos: int) -> memoryview:
        """The data of the chunk record at ``chunk_pos``, decompressed; ``_DamagedChunkError``
        where they do not decompress."""
        reader = self._reader
        info = reader.chunks[chunk_pos]
        reader.bio.seek(info.datapos)
        stored = reader.bio.read(info.datasize)
        if len(stored) != info.datasize:
            raise ValueError(f"the chunk at byte {chunk_pos} is cut off")
        try:
            return memoryview(info.decompressor(stored))
        except Exception as err:  # damaged compressed data
            raise _DamagedChunkError(f"its data do not decompress ({describe(err)})") from err

    def _lose_chunk(self, chunk_pos: int, entries: list[tuple[int, int, int, int, str]],
                    reason: str) -> None:
        """A chunk whose data do not decompress: warn, and count its messages (of the
        topics read; known from the index) as skipped, as for MCAP's damaged chunks."""
        counts: dict[str, int] = {}
        times = []
        for time_ns, pos, _, _, topic in entries:
            if pos == chunk_pos:
                counts[topic] = counts.get(topic, 0) + 1
                times.append(time_ns)
        per = ", ".join(f"{n} on {t}" for t, n in sorted(counts.items()))
        when = (f" (messages logged {min(times)}..{max(times)} ns, "
                f"{(min(times) - self._start_ns) / 1e9:.1f}-"
                f"{(max(times) - self._start_ns) / 1e9:.1f} s after the start)")
        self.lose(f"damaged chunk: {self.path.name}: the chunk at byte {chunk_pos}{when}: "
                  f"{reason}; its {sum(counts.values())} messages ({per}) were skipped",
                  counts, listed=True)

    def _close(self) -> None:
        self._close_reader()
