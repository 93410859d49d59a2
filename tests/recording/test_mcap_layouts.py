"""Valid MCAP files in every layout mcap's writer can make, and byte-built ones it cannot:
the exact counts and types, the header's profile, no warning, and a read through the
index wherever the file has one (issue 21)."""

from __future__ import annotations

import functools
import io
import itertools
import json
import operator
import struct
from pathlib import Path
from typing import Any

import pytest
from mcap.records import Chunk as McapChunk
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from paad_data.cli.main import app
from typer.testing import CliRunner

from paad_data.errors import RecordingError, TruncatedRecordingError
from paad_data.recording import mcap_store, open_recording
from tests.recording import mcap_bytes as mb
from tests.recording import writers as w

INDEX_SETS = [functools.reduce(operator.or_, bits, IndexType.NONE)
              for n in range(5) for bits in itertools.combinations(
                  [IndexType.ATTACHMENT, IndexType.CHUNK, IndexType.MESSAGE,
                   IndexType.METADATA], n)]
COMPRESSIONS = [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE]
_STORE = w.typestore(False)
_ITEMS = w.samples(_STORE, False, 4)


def _writer_file(path: Path, *, chunked: bool, index: IndexType, stats: bool,
                 offsets: bool, channels: bool, schemas: bool, extras: bool,
                 compression: CompressionType = CompressionType.ZSTD,
                 profile: str = "ros2", items: list[w.Sample] = _ITEMS) -> Path:
    """The standard content written by mcap's writer with the options given."""
    with path.open("wb") as out:
        writer = McapWriter(out, chunk_size=700, compression=compression, index_types=index,
                            repeat_channels=channels, repeat_schemas=schemas,
                            use_chunking=chunked, use_statistics=stats,
                            use_summary_offsets=offsets)
        writer.start(profile=profile, library="paad-data layout tests")
        if extras:
            writer.add_metadata("robot", {"name": "terrasentia"})
        ids: dict[str, int] = {}
        for k, s in enumerate(items):
            if s.topic not in ids:
                text, _ = _STORE.generate_msgdef(s.msgtype, ros_version=2)
                sid = writer.register_schema(name=s.msgtype, encoding="ros2msg",
                                             data=text.encode())
                ids[s.topic] = writer.register_channel(topic=s.topic, message_encoding="cdr",
                                                       schema_id=sid)
            writer.add_message(channel_id=ids[s.topic], log_time=s.log_time_ns,
                               data=bytes(_STORE.serialize_cdr(s.msg, s.msgtype)),
                               publish_time=s.log_time_ns)
            if extras and k == len(items) // 2:
                writer.add_attachment(create_time=1, log_time=s.log_time_ns,
                                      name="calibration.yaml", media_type="text/yaml",
                                      data=b"fx: 1.0\n" * 40)
        writer.finish()  # type: ignore[no-untyped-call]
    return path


def _expected(items: list[w.Sample]) -> dict[str, tuple[str, int]]:
    counts: dict[str, tuple[str, int]] = {}
    for s in items:
        counts[s.topic] = (s.msgtype, counts.get(s.topic, ("", 0))[1] + 1)
    return counts


def _check(path: Path, *, profile: str = "ros2", indexed: bool = True,
           items: list[w.Sample] = _ITEMS) -> None:
    """Exact topics, types and counts, the profile, no warning; read by the index (or,
    for a file without one, by the scan); every listed message yielded in order."""
    with open_recording(path) as rec:
        info = rec.info
        got = {t.name: (t.msgtype, t.count) for t in info.topics.values()}
        assert got == _expected(items), path.name
        assert info.profile == profile
        assert info.warnings == ()
        assert rec.scanned == ([] if indexed else [path.name])  # type: ignore[attr-defined]
        assert info.start_ns == min(s.log_time_ns for s in items)
        assert info.end_ns == max(s.log_time_ns for s in items)
        raws = [(r.topic, r.log_time_ns) for r in rec.raw_messages(list(info.topics))]
        assert raws == [(s.topic, s.log_time_ns) for s in items]
        assert rec.info.warnings == ()


@pytest.mark.parametrize(("stats", "channels", "schemas"),
                         list(itertools.product([True, False], repeat=3)))
@pytest.mark.parametrize("chunked", [True, False])
def test_every_writer_layout(tmp_path: Path, chunked: bool, stats: bool, channels: bool,
                             schemas: bool) -> None:
    """Every combination of mcap's writer options (index types, summary offsets,
    attachments and metadata looped here; the compression varies with them)."""
    for k, (index, offsets, extras) in enumerate(itertools.product(
            INDEX_SETS, [True, False], [True, False])):
        path = _writer_file(tmp_path / f"f{k}.mcap", chunked=chunked, index=index,
                            stats=stats, offsets=offsets, channels=channels,
                            schemas=schemas, extras=extras,
                            compression=COMPRESSIONS[k % len(COMPRESSIONS)])
        _check(path, indexed=chunked and bool(index & IndexType.CHUNK))


def test_minimal_summary_is_read_through_the_index(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """Statistics and chunk indexes only (no Channel or Schema records in the summary,
    as Foxglove's, Rust and Go writers may write): no scan, and only a small part of the
    file is read to open it (its definitions are in the first chunk)."""
    items = w.samples(_STORE, False, 60)
    path = _writer_file(tmp_path / "minimal.mcap", chunked=True, index=IndexType.ALL,
                        stats=True, offsets=True, channels=False, schemas=False,
                        extras=True, items=items)

    def no_scan(*_: object) -> None:
        raise AssertionError("scanned")

    read = [0]
    real_open = Path.open

    class Counting(io.BufferedReader):
        def read(self, size: int | None = -1) -> bytes:
            data = super().read(size)
            read[0] += len(data)
            return data

    def counting_open(self: Path, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        if mode == "rb" and self == path:
            return Counting(real_open(self, "rb", buffering=0))
        return real_open(self, mode, *args, **kwargs)

    monkeypatch.setattr(mcap_store._RecordScan, "__iter__", no_scan)
    monkeypatch.setattr(Path, "open", counting_open)
    with open_recording(path) as rec:
        opened = read[0]
        assert rec.info.warnings == ()
        assert {t.name: (t.msgtype, t.count) for t in rec.info.topics.values()} == \
            _expected(items)
        assert sum(1 for _ in rec.messages(list(rec.info.topics))) == len(items)
    assert opened < path.stat().st_size / 4, (opened, path.stat().st_size)


@pytest.mark.parametrize("profile", ["", "ros1", "ros2", "x-custom"])
def test_profile_is_the_headers(tmp_path: Path, profile: str) -> None:
    path = _writer_file(tmp_path / "p.mcap", chunked=True, index=IndexType.ALL, stats=True,
                        offsets=True, channels=True, schemas=True, extras=False,
                        profile=profile)
    _check(path, profile=profile)
    with open_recording(path) as rec:  # cdr data: ROS2 unless the profile says ROS1
        assert rec.info.format == ("mcap-ros1" if profile == "ros1" else "mcap-ros2")


def test_inspect_json_on_writer_layouts(tmp_path: Path) -> None:
    """``inspect --json`` over a folder of writer layouts: per-topic counts and types,
    the profile, the encodings, no warning."""
    folder = tmp_path / "layouts"
    folder.mkdir()
    combos = list(itertools.product([True, False], repeat=4))
    for k, (chunked, stats, channels, schemas) in enumerate(combos):
        _writer_file(folder / f"f{k:02d}.mcap", chunked=chunked, stats=stats,
                     channels=channels, schemas=schemas, extras=True, offsets=k % 2 == 0,
                     index=IndexType.ALL if k % 3 else IndexType.CHUNK)
    result = CliRunner().invoke(app, ["inspect", "--json", str(folder)])
    assert result.exit_code == 0, result.output
    reports = json.loads(result.stdout)
    assert len(reports) == len(combos)
    want = {t: {"type": m, "count": n, "message_encoding": "cdr",
                "schema_encoding": "ros2msg"} for t, (m, n) in _expected(_ITEMS).items()}
    for report in reports:
        assert (report["format"], report["profile"], report["warnings"]) == \
            ("mcap-ros2", "ros2", []), report["path"]
        got = {t["topic"]: {k: t[k] for k in ("type", "count", "message_encoding",
                                              "schema_encoding")} for t in report["topics"]}
        assert got == want, report["path"]


# -- byte-built variants ----------------------------------------------------------------
def _ros_spec(**kw: Any) -> mb.Spec:
    """The standard content as a byte-built Spec: one schema and channel per topic."""
    topics = list(dict.fromkeys(s.topic for s in _ITEMS))
    schemas, channels = [], []
    for k, topic in enumerate(topics, 1):
        msgtype = w.TOPICS[topic]
        text, _ = _STORE.generate_msgdef(msgtype, ros_version=2)
        schemas.append((k, msgtype, "ros2msg", text.encode()))
        channels.append((k, k, topic, "cdr"))
    messages = [(topics.index(s.topic) + 1, s.log_time_ns,
                 bytes(_STORE.serialize_cdr(s.msg, s.msgtype))) for s in _ITEMS]
    return mb.Spec(schemas=schemas, channels=channels, messages=messages, **kw)


BYTE_LAYOUTS: dict[str, dict[str, Any]] = {
    "full": {},
    "stats-and-chunk-indexes-only": {"summary_schemas": False, "summary_channels": False},
    "channels-without-schemas": {"summary_schemas": False},
    "definitions-top-level": {"definitions_in_chunks": False, "summary_schemas": False,
                              "summary_channels": False},
    "no-message-indexes-no-stats": {"message_indexes": False, "statistics": False,
                                    "summary_channels": False, "summary_schemas": False},
    "no-statistics": {"statistics": False, "summary_offsets": False},
    "uncompressed": {"zstd": False, "summary_channels": False},
    "one-chunk": {"per_chunk": 1000},
    "unchunked": {"per_chunk": 0},
    "unchunked-no-summary": {"per_chunk": 0, "summary_schemas": False,
                             "summary_channels": False, "statistics": False},
}


@pytest.mark.parametrize("pad", [0, 7])
@pytest.mark.parametrize("layout", list(BYTE_LAYOUTS))
def test_byte_built_layouts(tmp_path: Path, layout: str, pad: int) -> None:
    """Records padded with trailing bytes are skipped; every layout reads exactly."""
    path = tmp_path / f"{layout}.mcap"
    path.write_bytes(mb.build(_ros_spec(pad=pad, **BYTE_LAYOUTS[layout])))
    # Valid MCAP for mcap's own stream reader too; it skips the padding of top-level
    # records but not of those inside a chunk, so padded chunks are not broken up.
    with path.open("rb") as src:
        records = list(StreamReader(src, emit_chunks=pad > 0).records)
    chunks = [r for r in records if isinstance(r, McapChunk)]
    assert sum(isinstance(r, McapMessage) for r in records) == (0 if chunks else len(_ITEMS))
    _check(path, indexed=not layout.startswith("unchunked"))


def _mixed_spec(**kw: Any) -> mb.Spec:
    """ROS2 topics beside protobuf, JSON (with and without a schema), flatbuffer and an
    unknown encoding, as Foxglove's writers make them."""
    spec = _ros_spec(**kw)
    others = [
        (11, "foxglove.Log", "protobuf", b"\n\x0bfoxglove.Log", "/log", "protobuf"),
        (12, "Pose", "jsonschema", b'{"type": "object"}', "/pose_json", "json"),
        (0, "", "", b"", "/free_json", "json"),
        (13, "Grid", "flatbuffer", b"\x00\x01\x02\x03", "/grid", "flatbuffer"),
        (14, "thing", "x-schema", b"?", "/thing", "x-unknown"),
        (0, "", "", b"", "/cdr_without_schema", "cdr"),
    ]
    for k, (sid, name, s_enc, data, topic, m_enc) in enumerate(others, 11):
        if sid:
            spec.schemas.append((sid, name, s_enc, data))
        spec.channels.append((k, sid, topic, m_enc))
        spec.messages += [(k, w.START_NS + 10 + j, b'{"a": 1}') for j in range(2)]
    spec.messages.sort(key=lambda m: m[1])
    return spec


EXPECTED_MIXED = {
    "/log": ("foxglove.Log", "protobuf", "protobuf"),
    "/pose_json": ("Pose", "json", "jsonschema"),
    "/free_json": ("", "json", ""),
    "/grid": ("Grid", "flatbuffer", "flatbuffer"),
    "/thing": ("thing", "x-unknown", "x-schema"),
    "/cdr_without_schema": ("", "cdr", ""),
    **{t: (m, "cdr", "ros2msg") for t, m in w.TOPICS.items()},
}


@pytest.mark.parametrize("profile", ["", "ros1", "ros2", "x-custom"])
@pytest.mark.parametrize("minimal", [False, True])
def test_inspect_json_states_profile_and_encodings(tmp_path: Path, profile: str,
                                                   minimal: bool) -> None:
    spec = _mixed_spec(profile=profile, summary_channels=not minimal,
                       summary_schemas=not minimal, pad=3)
    path = tmp_path / "mixed.mcap"
    path.write_bytes(mb.build(spec))
    result = CliRunner().invoke(app, ["inspect", "--json", str(path)])
    assert result.exit_code == 0, result.output
    (report,) = json.loads(result.stdout)
    assert report["profile"] == profile
    assert report["warnings"] == []
    assert report["format"] == ("mcap-ros1" if profile == "ros1" else "mcap-ros2")
    got = {t["topic"]: (t["type"], t["message_encoding"], t["schema_encoding"])
           for t in report["topics"]}
    assert got == EXPECTED_MIXED
    counts = {t["topic"]: t["count"] for t in report["topics"]}
    assert counts == {t: 2 if t not in w.TOPICS else 4 for t in EXPECTED_MIXED}


def test_non_ros_mcap_is_plain_mcap(tmp_path: Path) -> None:
    spec = _mixed_spec(profile="")
    keep = {k for k, _, topic, enc in spec.channels if enc not in ("cdr", "ros1")}
    spec.channels = [c for c in spec.channels if c[0] in keep]
    spec.messages = [m for m in spec.messages if m[0] in keep]
    path = tmp_path / "foxglove.mcap"
    path.write_bytes(mb.build(spec))
    with open_recording(path) as rec:
        assert rec.info.format == "mcap"
        assert rec.info.warnings == ()
        assert rec.scanned == []  # type: ignore[attr-defined]


@pytest.mark.parametrize(("topic", "needle"), [
    ("/log", "message encoding 'protobuf'"),
    ("/pose_json", "message encoding 'json'"),
    ("/grid", "message encoding 'flatbuffer'"),
    ("/thing", "message encoding 'x-unknown'"),
    ("/cdr_without_schema", "no schema (schema id 0)"),
])
def test_undecodable_topic_is_refused_by_name(tmp_path: Path, topic: str,
                                              needle: str) -> None:
    path = tmp_path / "mixed.mcap"
    path.write_bytes(mb.build(_mixed_spec()))
    with open_recording(path) as rec:
        with pytest.raises(RecordingError) as err:
            rec.messages([topic])
        text = str(err.value)
        assert needle in text and topic in text and str(path) in text
        assert "\n" not in text
        # The ROS topics of the same file still decode.
        assert sum(1 for _ in rec.messages([w.SCAN, w.PLAN])) == 8


def test_cdr_with_a_foreign_schema_encoding_is_refused(tmp_path: Path) -> None:
    spec = _ros_spec()
    spec.schemas = [(k, n, "omgidl" if k == 1 else e, d) for k, n, e, d in spec.schemas]
    path = tmp_path / "omg.mcap"
    path.write_bytes(mb.build(spec))
    with open_recording(path) as rec:
        topic = spec.channels[0][2]
        assert rec.info.topics[topic].schema_encoding == "omgidl"
        with pytest.raises(RecordingError, match=rf"{topic}: schema encoding 'omgidl'"):
            rec.messages([topic])


# -- damage is still damage -------------------------------------------------------------
@pytest.mark.parametrize("layout", ["stats-and-chunk-indexes-only", "no-statistics"])
@pytest.mark.parametrize("fraction", [0.4, 0.8, 0.99])
def test_truncated_minimal_summary_warns(tmp_path: Path, layout: str,
                                         fraction: float) -> None:
    data = mb.build(_ros_spec(**BYTE_LAYOUTS[layout]))
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: int(len(data) * fraction)])
    try:
        with open_recording(path) as rec:
            info = rec.info
            n = sum(1 for _ in rec.raw_messages(list(info.topics)))
    except TruncatedRecordingError:
        assert fraction < 0.5
        return
    assert any(x.startswith("truncated:") for x in info.warnings), info.warnings
    assert 0 < n == info.message_count <= len(_ITEMS)


def test_counts_naming_an_absent_channel_are_damage(tmp_path: Path) -> None:
    """A minimal summary whose statistics name a channel no record defines is damaged:
    scanned, with the warning, and the counts are what the scan finds."""
    spec = _ros_spec(summary_channels=False, summary_schemas=False)
    data = bytearray(mb.build(spec))
    (pos,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)  # summary start
    while data[pos] != mb.STATISTICS:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    end = pos + 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    assert struct.unpack_from("<HQ", data, end - 10) == (4, 4)  # the last channel's count
    data[end - 10] = 9  # channel 4 becomes channel 9, which no record defines
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(data))
    with open_recording(path) as rec:
        info = rec.info
        assert any("summary section is cut off or damaged" in x for x in info.warnings)
        assert info.message_count == len(_ITEMS)
        assert rec.scanned == [path.name]  # type: ignore[attr-defined]


def test_extraction_refuses_an_undecodable_camera(tmp_path: Path) -> None:
    """The camera topic holds protobuf messages: extraction (and inspect's forecast of
    it) fails with one line naming the topic and the encoding, never a traceback."""
    spec = _ros_spec()
    spec.channels = [(c, s, t, "protobuf" if t == w.CAMERA else e)
                     for c, s, t, e in spec.channels]
    path = tmp_path / "proto_camera.mcap"
    path.write_bytes(mb.build(spec))
    runner = CliRunner()
    result = runner.invoke(app, ["inspect", "--json", str(path)])
    assert result.exit_code == 0, result.output
    (report,) = json.loads(result.stdout)
    assert report["extract"]["ok"] is False
    assert f"topic {w.CAMERA}: message encoding 'protobuf'" in report["extract"]["error"]
    result = runner.invoke(app, ["extract", str(path), "-o", str(tmp_path / "ds")])
    # The CLI's entry point prints this error as its one line (paad_data.cli.main.run).
    assert isinstance(result.exception, RecordingError), result.output
    text = str(result.exception)
    assert "message encoding 'protobuf'" in text and w.CAMERA in text and "\n" not in text
