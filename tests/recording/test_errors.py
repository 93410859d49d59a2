"""Damaged, empty and foreign inputs: a PaadError naming the path, or what can be read."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest

from paad_data.errors import (
    EmptyRecordingError,
    MessageTypeError,
    NotARecordingError,
    PaadError,
    TopicError,
    TruncatedRecordingError,
    UsageError,
)
from paad_data.recording import find_recordings, open_recording
from tests.recording import writers as w

CUT_LAYOUTS = ("ros1", "mcap-ros1", "mcap-ros2")


def _names(err: Exception, path: Path) -> None:
    """A one-line message that names the recording."""
    assert str(path) in str(err)
    assert "\n" not in str(err)


def _read_all(path: Path) -> tuple[list[str], list[tuple[str, int]]]:
    with open_recording(path) as rec:
        got = [(m.topic, m.log_time_ns) for m in rec.messages(list(rec.info.topics))]
        info = rec.info
    if any(x.startswith("undecodable:") for x in info.warnings):
        assert len(got) < info.message_count
    elif any(x.startswith(("damaged chunk:", "damaged:")) for x in info.warnings):
        # Chunks found damaged while opening are not listed; those found reading are.
        assert len(got) <= info.message_count
    else:
        assert len(got) == info.message_count
    assert got == sorted(got, key=lambda m: m[1])
    return list(info.warnings), got


@pytest.mark.parametrize("layout", CUT_LAYOUTS)
@pytest.mark.parametrize("fraction", [0.15, 0.5, 0.8, 0.97])
def test_truncated_reads_what_is_there(tmp_path: Path, layout: str, fraction: float) -> None:
    path, items = w.write_layout(layout, tmp_path, n=30)
    data = path.read_bytes()
    cut = tmp_path / f"cut{path.suffix}"
    cut.write_bytes(data[: int(len(data) * fraction)])
    try:
        warnings, got = _read_all(cut)
    except TruncatedRecordingError as err:
        _names(err, cut)
        return
    assert any(x.startswith("truncated:") for x in warnings), warnings
    full = {(s.topic, s.log_time_ns) for s in items}
    assert set(got) <= full
    assert 0 < len(got) <= len(items)
    if fraction >= 0.5:
        assert len(got) >= len(items) * (fraction - 0.4)


def test_truncated_to_nothing(tmp_path: Path) -> None:
    path, _ = w.write_layout("ros1", tmp_path)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(path.read_bytes()[:200])
    with pytest.raises(TruncatedRecordingError, match=r"cut\.bag"):
        open_recording(cut)


@pytest.mark.parametrize("layout", w.LAYOUTS)
def test_byte_flips_give_paad_errors_only(tmp_path: Path, layout: str) -> None:
    path, _ = w.write_layout(layout, tmp_path)
    files = [path] if path.is_file() else sorted(path.iterdir())
    target = max(files, key=lambda f: f.stat().st_size)
    original = target.read_bytes()
    for offset in range(13, len(original), max(1, len(original) // 23)):
        damaged = bytearray(original)
        damaged[offset] ^= 0xFF
        target.write_bytes(bytes(damaged))
        try:
            _read_all(path)
        except PaadError as err:
            _names(err, path)
    target.write_bytes(original)


def test_not_a_recording(tmp_path: Path) -> None:
    junk = tmp_path / "notes.bag"
    junk.write_text("these are my notes, not a bag\n")
    with pytest.raises(NotARecordingError, match=r"notes\.bag"):
        open_recording(junk)


def test_empty_file(tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(NotARecordingError, match="empty"):
        open_recording(empty)


def test_missing_path(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match=r"nope\.bag"):
        open_recording(tmp_path / "nope.bag")
    with pytest.raises(UsageError, match="nope"):
        find_recordings([tmp_path / "nope"])


def test_recording_without_messages(tmp_path: Path) -> None:
    path = w.write_ros1(tmp_path / "none.bag", [], w.typestore(True))
    with open_recording(path) as rec:
        assert rec.info.message_count == 0
        assert rec.info.topics == {}
    assert issubclass(EmptyRecordingError, PaadError)


@pytest.mark.parametrize("layout", ["ros2-sqlite3", "ros2-mcap"])
def test_folder_without_metadata(tmp_path: Path, layout: str) -> None:
    path, items = w.write_layout(layout, tmp_path)
    (path / "metadata.yaml").unlink()
    assert find_recordings([tmp_path]) == sorted(path.iterdir())
    warnings, got = _read_all(path)
    assert any("metadata.yaml" in x for x in warnings)
    assert got == [(s.topic, s.log_time_ns) for s in items]


def test_folder_with_nothing_readable(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "readme.txt").write_text("x")
    with pytest.raises(NotARecordingError, match=r"metadata\.yaml"):
        open_recording(tmp_path / "bag")


def test_metadata_count_mismatch_storage_wins(tmp_path: Path) -> None:
    """A metadata.yaml that disagrees with its storage never hides the messages."""
    path, items = w.write_layout("ros2-mcap", tmp_path)
    meta = path / "metadata.yaml"
    text = meta.read_text()
    text = text.replace("serialization_format: cdr", "serialization_format: wrong")
    text = text.replace("offered_qos_profiles:", "offered_qos_profiles_x:")
    meta.write_text(text)
    _, got = _read_all(path)
    assert len(got) == len(items)


def test_unknown_topic_lists_present(tmp_path: Path) -> None:
    path, _ = w.write_layout("ros1", tmp_path)
    with open_recording(path) as rec, pytest.raises(TopicError, match=r"/scan \(sensor_msgs"):
        rec.messages(["/nope"])


def _sqlite_without_definitions(tmp_path: Path, extra: str | None = None) -> Path:
    """A ROS2 sqlite bag (no stored definitions), optionally with an other_msgs/Foo topic."""
    defs = {"other_msgs/msg/Foo": "int32 a\nstring b\n"} if extra else {}
    store = w.typestore(False, defs)
    items = w.samples(store, False, 3)
    if extra:
        foo = store.types["other_msgs/msg/Foo"]
        items += [w.Sample(extra, "other_msgs/msg/Foo", w.START_NS + k, foo(a=k, b=f"x{k}"))
                  for k in range(3)]
        items.sort(key=lambda s: s.log_time_ns)
    path = w.write_ros2(tmp_path / "bag", items, store, "sqlite3")
    db = next(path.glob("*.db3"))
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM message_definitions")
    return path


def test_packaged_terrabot_without_stored_definition(tmp_path: Path) -> None:
    path = _sqlite_without_definitions(tmp_path)
    with open_recording(path) as rec:
        modes = [m.msg.drive_mode for m in rec.messages([w.MODE])]
    assert modes == [1, 2, 2]


def test_custom_type_without_definition(tmp_path: Path) -> None:
    path = _sqlite_without_definitions(tmp_path, extra="/foo")
    with open_recording(path) as rec:
        assert rec.info.topics["/foo"].msgtype == "other_msgs/msg/Foo"
        assert rec.info.topics["/foo"].count == 3
        assert len(list(rec.messages([w.SCAN]))) == 3
        with pytest.raises(MessageTypeError) as err:
            rec.messages(["/foo"])
    text = str(err.value)
    for part in ("other_msgs/msg/Foo", "/foo", "--msg-dir", "schemas/msg", str(path)):
        assert part in text


@pytest.mark.parametrize("layout", ["nested", "flat"])
def test_msg_dir_resolution(tmp_path: Path, layout: str) -> None:
    path = _sqlite_without_definitions(tmp_path, extra="/foo")
    folder = tmp_path / "defs"
    target = folder / "other_msgs" / "msg" if layout == "nested" else folder / "other_msgs"
    target.mkdir(parents=True)
    (target / "Foo.msg").write_text("# a custom type\nint32 a\nstring b\n")
    msg_dir = folder if layout == "nested" else target
    with open_recording(path, msg_dirs=[msg_dir]) as rec:
        got = [(m.msg.a, m.msg.b) for m in rec.messages(["/foo"])]
    assert got == [(0, "x0"), (1, "x1"), (2, "x2")]


def test_msg_dir_resolves_dependencies(tmp_path: Path) -> None:
    """A --msg-dir type that refers to another --msg-dir type and to a standard one."""
    store = w.typestore(False, {"other_msgs/msg/Inner": "float64 v\n",
                                "other_msgs/msg/Outer": "std_msgs/Header header\nInner[] xs\n"})
    outer, inner = store.types["other_msgs/msg/Outer"], store.types["other_msgs/msg/Inner"]
    hdr = store.types["std_msgs/msg/Header"](
        stamp=store.types["builtin_interfaces/msg/Time"](sec=5, nanosec=7), frame_id="f")
    items = [w.Sample("/o", "other_msgs/msg/Outer", w.START_NS,
                      outer(header=hdr, xs=[inner(v=1.5), inner(v=2.5)]))]
    path = w.write_ros2(tmp_path / "bag", items, store, "sqlite3")
    with sqlite3.connect(next(path.glob("*.db3"))) as con:
        con.execute("DELETE FROM message_definitions")
    defs = tmp_path / "defs" / "other_msgs" / "msg"
    defs.mkdir(parents=True)
    (defs / "Outer.msg").write_text("std_msgs/Header header\nInner[] xs\n")
    with open_recording(path, [tmp_path / "defs"]) as rec, pytest.raises(
            MessageTypeError, match="other_msgs/msg/Inner"):
        rec.messages(["/o"])
    (defs / "Inner.msg").write_text("float64 v\n")
    with open_recording(path, [tmp_path / "defs"]) as rec:
        (msg,) = [m.msg for m in rec.messages(["/o"])]
    assert [x.v for x in msg.xs] == [1.5, 2.5]
    assert msg.header.stamp.sec == 5


def _ros2_bag(path: Path, mode: str | None = None, storage: str = "sqlite3") -> Path:
    """The test messages as a ROS2 bag (version 9) in ``storage``, zstd-compressed per
    ``mode`` ("file", "message" or None)."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    store = w.typestore(False)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer2(path, version=9, storage_plugin=plugin)
    if mode is not None:
        writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    with writer:
        conns = {t: writer.add_connection(t, m, typestore=store) for t, m in w.TOPICS.items()}
        for s in w.samples(store, False, 3):
            writer.write(conns[s.topic], s.log_time_ns, store.serialize_cdr(s.msg, s.msgtype))
    return path


def test_ros2_zstd_file_compression(tmp_path: Path) -> None:
    """A .db3.zstd storage file (compression_mode FILE) reads like the plain one."""
    items = w.samples(w.typestore(False), False, 3)
    path = _ros2_bag(tmp_path / "zbag", "file")
    assert any(p.name.endswith(".zstd") for p in path.iterdir())
    _, got = _read_all(path)
    assert got == [(s.topic, s.log_time_ns) for s in items]
    copy = tmp_path / "copy"
    shutil.copytree(path, copy)
    assert find_recordings([tmp_path]) == [copy, path]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_zstd_message_compression(tmp_path: Path, storage: str) -> None:
    """compression_mode MESSAGE: each message's data is zstd-compressed on its own, in
    either storage; read like the plain bag, the same decoded messages."""
    items = w.samples(w.typestore(False), False, 3)
    paths = {mode: _ros2_bag(tmp_path / f"bag-{mode}", mode, storage)
             for mode in (None, "message")}
    assert "compression_mode: message" in (paths["message"] /
                                           "metadata.yaml").read_text().lower()

    def decoded(path: Path) -> list[tuple[str, int, str]]:
        with open_recording(path) as rec:
            return [(m.topic, m.log_time_ns, repr(m.msg)) for m in rec.messages(list(w.TOPICS))]

    got = decoded(paths["message"])
    assert len(got) == len(items) and got == decoded(paths[None])


def test_a_msg_dir_definition_wins_over_the_packaged_one(tmp_path: Path) -> None:
    """A recording without stored definitions whose Terrabot has another field order: the
    definition the user gives with --msg-dir is used, not paad-data's schemas/msg."""
    from paad_data.recording.types import ENC_CDR, TypeResolver

    alt = ("std_msgs/Header header\nint8 drive_mode\nint8 robot_controller_selection\n"
           "int8 datalog_switch\n")
    folder = tmp_path / "defs" / "fpn_msgs" / "msg"
    folder.mkdir(parents=True)
    (folder / "Terrabot.msg").write_text(alt)
    msgtype = "fpn_msgs/msg/Terrabot"
    packaged = TypeResolver(tmp_path / "x", ENC_CDR).typestore(msgtype, "/mode", None)
    given = TypeResolver(tmp_path / "x", ENC_CDR, [tmp_path / "defs"]).typestore(
        msgtype, "/mode", None)
    names_of = [name for name, _ in given.fielddefs[msgtype][1]]
    assert names_of == ["header", "drive_mode", "robot_controller_selection", "datalog_switch"]
    assert names_of != [name for name, _ in packaged.fielddefs[msgtype][1]]


def test_a_message_whose_zstd_data_is_damaged_is_skipped_and_counted(tmp_path: Path) -> None:
    import sqlite3

    items = w.samples(w.typestore(False), False, 3)
    path = _ros2_bag(tmp_path / "bag", "message")
    (db,) = path.glob("*.db3")
    with sqlite3.connect(db) as con:
        con.execute("UPDATE messages SET data = ? WHERE id = (SELECT MAX(id) FROM messages)",
                    (b"\x28\xb5\x2f\xfd-damaged",))  # a topic's last: not its first
    with open_recording(path) as rec:
        got = list(rec.messages(list(w.TOPICS)))
        warnings = rec.info.warnings
    assert len(got) == len(items) - 1
    assert any(t.startswith("undecodable: skipped 1 damaged messages on ") for t in warnings)
