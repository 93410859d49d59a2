"""Each bad input of issue 10 through the CLI: its exit code and one error line naming the
file, topic or value; or, where the input is partly readable, what was kept and lost."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import zarr

from paad_data import errors, names
from paad_data.resources import packaged_msg_definitions
from paad_data.store import layout
from paad_data.store.index import complete_shards
from paad_data.synth.messages import MSGTYPES, typestore
from tests.faults import corpus as c
from tests.faults.conftest import Cli, Synthetic


def only_shard(dataset: Path) -> zarr.Group:
    (shard,) = complete_shards(dataset)
    return zarr.open_group(str(layout.shard_path(dataset, shard)), mode="r")


@pytest.fixture(scope="module")
def full_samples(synthetic: Synthetic, tmp_path_factory: pytest.TempPathFactory
                 ) -> dict[str, int]:
    """Samples of each intact synthetic recording."""
    from paad_data.extraction.run import extract

    root = tmp_path_factory.mktemp("full")
    out = {}
    for name in ("bag", "mcap", "mcap_cdr", "ros2"):
        (result,) = extract([getattr(synthetic, name)], root / name, workers=1)
        out[name] = result.n_samples
    return out


def test_not_a_recording(tmp_path: Path, cli: Cli) -> None:
    junk = tmp_path / "notes.bag"
    junk.write_text("field notes, not a bag\n")
    for command in ("extract", "inspect"):
        r = cli(command, junk, "-o" if command == "extract" else "--json",
                *([tmp_path / "ds"] if command == "extract" else []))
        assert r.code == errors.NotARecordingError.exit_code, r
        if command == "extract":
            line = r.error_line()
            assert "notes.bag: not a recording" in line
            assert not complete_shards(tmp_path / "ds")


def test_as_a_user_runs_it(tmp_path: Path, synthetic: Synthetic) -> None:
    """``python -m paad_data``: the exit code and stderr of a real process."""
    junk = tmp_path / "notes.mcap"
    junk.write_bytes(b"\x89MCAX" + bytes(100))
    proc = subprocess.run([sys.executable, "-m", "paad_data", "extract", str(junk), "-o",
                           str(tmp_path / "ds"), "--workers", "1"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == errors.NotARecordingError.exit_code
    assert "Traceback" not in proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.startswith("paad-data: error:")]
    assert len(lines) == 1 and "notes.mcap" in lines[0], proc.stderr


def test_truncated_ros1_bag_keeps_what_is_readable(
    tmp_path: Path, synthetic: Synthetic, full_samples: dict[str, int], cli: Cli,
    caplog: pytest.LogCaptureFixture,
) -> None:
    data = synthetic.bag.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    r = cli("extract", cut, "-o", tmp_path / "ds", "--workers", "1")
    assert r.code == 0, r
    n = only_shard(tmp_path / "ds").attrs[names.ATTR_N_SAMPLES]
    assert 0 < n < full_samples["bag"]
    # Logged once (by the recording), not again by the extraction.
    (warning,) = [rec.getMessage() for rec in caplog.records if "truncated:" in rec.getMessage()]
    assert "cut.bag" in warning and "could not be read" in warning and "%" in warning
    assert "messages recovered" in warning


def test_truncated_mcap(tmp_path: Path, synthetic: Synthetic, full_samples: dict[str, int],
                        cli: Cli, caplog: pytest.LogCaptureFixture) -> None:
    data = synthetic.mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.9)])  # the first 4 MiB chunk survives
    r = cli("extract", cut, "-o", tmp_path / "ds", "--workers", "1")
    assert r.code == 0, r
    n = only_shard(tmp_path / "ds").attrs[names.ATTR_N_SAMPLES]
    assert 0 < n < full_samples["mcap"]
    found = [rec.getMessage() for rec in caplog.records if "truncated:" in rec.getMessage()]
    assert len(found) == 1 and "truncated: cut.mcap" in found[0], found
    assert "could not be read" in found[0]
    # Cut inside the first chunk: nothing is readable, and the message says so.
    cut.write_bytes(data[: len(data) // 3])
    r = cli("extract", cut, "-o", tmp_path / "ds2", "--workers", "1")
    assert r.code == errors.TruncatedRecordingError.exit_code
    line = r.error_line()
    assert "cut.mcap" in line and "truncated" in line and "no complete message" in line


def test_ros2_folder_without_metadata(tmp_path: Path, synthetic: Synthetic,
                                      full_samples: dict[str, int], cli: Cli,
                                      caplog: pytest.LogCaptureFixture) -> None:
    folder = tmp_path / "bag_no_meta"
    shutil.copytree(synthetic.ros2, folder)
    (folder / "metadata.yaml").unlink()
    r = cli("extract", folder, "-o", tmp_path / "ds", "--workers", "1")
    assert r.code == 0, r
    assert only_shard(tmp_path / "ds").attrs[names.ATTR_N_SAMPLES] == full_samples["ros2"]
    assert any("metadata.yaml" in rec.getMessage() for rec in caplog.records
               if rec.levelname == "WARNING")
    r = cli("inspect", folder)
    assert r.code == 0, r
    assert "metadata.yaml" in r.out


def test_missing_topic_lists_the_topics_present(tmp_path: Path, synthetic: Synthetic,
                                                cli: Cli) -> None:
    bag = c.rewrite_bag(synthetic.bag, tmp_path / "no_lidar.bag",
                        lambda it: () if it.topic == c.LIDAR else (it,))
    r = cli("extract", bag, "-o", tmp_path / "ds", "--workers", "1")
    assert r.code == errors.TopicError.exit_code
    line = r.error_line()
    assert "no_lidar.bag" in line and c.LIDAR in line and "sensor_msgs/msg/LaserScan" in line
    for role in ("camera", "plan", "mode"):
        assert f"{c.TOPICS_BY_ROLE[role]} ({MSGTYPES[role]}" in line, line
    assert not complete_shards(tmp_path / "ds")


def test_misnamed_topic(tmp_path: Path, synthetic: Synthetic, cli: Cli,
                        caplog: pytest.LogCaptureFixture) -> None:
    # One LaserScan topic under another name: found by its type, with a warning.
    renamed = c.rewrite_bag(synthetic.bag, tmp_path / "renamed.bag", lambda it: (
        it._replace(topic="/front_scan") if it.topic == c.LIDAR else it,))
    r = cli("extract", renamed, "-o", tmp_path / "ds", "--workers", "1")
    assert r.code == 0, r
    assert only_shard(tmp_path / "ds").attrs[names.ATTR_TOPICS]["lidar"]["topic"] == "/front_scan"
    assert any("using /front_scan" in rec.getMessage() for rec in caplog.records)
    # Two of them: which one is meant cannot be guessed.
    two = c.rewrite_bag(synthetic.bag, tmp_path / "two.bag", lambda it: (
        (it._replace(topic="/front_scan"), it._replace(topic="/rear_scan"))
        if it.topic == c.LIDAR else (it,)))
    r = cli("extract", two, "-o", tmp_path / "ds2", "--workers", "1")
    assert r.code == errors.TopicError.exit_code
    line = r.error_line()
    assert "two.bag" in line and "several topics" in line
    assert "/front_scan (sensor_msgs/msg/LaserScan" in line
    assert "/rear_scan (sensor_msgs/msg/LaserScan" in line
    assert "topics.lidar.topic" in line


def test_topic_of_an_unexpected_type(tmp_path: Path, synthetic: Synthetic, cli: Cli) -> None:
    store = typestore(1)
    rng = store.types["sensor_msgs/msg/Range"]

    def as_range(it: c.Item) -> tuple[c.Item, ...]:
        if it.topic != c.LIDAR:
            return (it,)
        msg = rng(header=it.msg.header, radiation_type=1, field_of_view=0.1, min_range=0.1,
                  max_range=10.0, range=2.0)
        return (it._replace(msgtype="sensor_msgs/msg/Range", msg=msg),)

    bag = c.rewrite_bag(synthetic.bag, tmp_path / "range.bag", as_range)
    r = cli("extract", bag, "-o", tmp_path / "ds", "--workers", "1")
    assert r.code == errors.TopicError.exit_code
    line = r.error_line()
    assert "range.bag" in line and f"topic {c.LIDAR} (lidar) has type sensor_msgs/msg/Range" in line
    assert "expected sensor_msgs/msg/LaserScan" in line
    # The same through a config naming the camera topic as the plan.
    config = tmp_path / "plan.toml"
    config.write_text(f'[topics.plan]\ntopic = "{c.CAMERA}"\n')
    r = cli("extract", synthetic.bag, "-o", tmp_path / "ds", "--config", config)
    assert r.code == errors.TopicError.exit_code
    assert "has type sensor_msgs/msg/CompressedImage, expected geometry_msgs" in r.error_line()


@pytest.mark.parametrize(("role", "old", "new"), [
    ("plan", "Pose[] poses", "Pose[] posez"),
    ("plan", "Point position", "Point positioN"),
    ("lidar", "float32[] ranges", "float32[] rangez"),
])
def test_stored_definition_that_is_not_the_standard_one(
    tmp_path: Path, synthetic: Synthetic, cli: Cli, role: str, old: str, new: str
) -> None:
    """Found by the fuzz test: a flipped byte in a stored definition renames a field."""
    text, _ = typestore(1).generate_msgdef(MSGTYPES[role])
    assert old in text
    topic = c.TOPICS_BY_ROLE[role]
    bag = c.rewrite_bag(synthetic.bag, tmp_path / "odd.bag",
                        msgdefs={topic: text.replace(old, new)})
    for command in ("extract", "inspect"):
        r = cli(command, bag, *(["-o", tmp_path / "ds"] if command == "extract" else []))
        if command == "inspect":  # the summary, saying why extraction would fail
            assert r.code == 0, r
            assert "definition is not the standard one" in r.out
            continue
        assert r.code == errors.TopicError.exit_code, r
        line = r.error_line()
        assert "odd.bag" in line and f"topic {topic} ({role})" in line, line
        assert "definition is not the standard one" in line, line


def test_custom_type_without_a_definition(tmp_path: Path, synthetic: Synthetic,
                                          full_samples: dict[str, int], cli: Cli) -> None:
    custom = "acme_msgs/msg/DriveState"

    def schema_for(topic: str, schema: object) -> tuple[str, bytes]:
        if topic == c.MODE:
            return custom, b""  # the recording carries no definition for it
        return schema.name, schema.data  # type: ignore[attr-defined]

    rec = c.rewrite_mcap(synthetic.mcap_cdr, tmp_path / "custom.mcap", schema_for)
    r = cli("extract", rec, "-o", tmp_path / "ds", "--workers", "1")
    assert r.code == errors.MessageTypeError.exit_code
    line = r.error_line()
    for part in ("custom.mcap", custom, c.MODE, "schemas/msg", "--msg-dir"):
        assert part in line, line
    defs = tmp_path / "defs" / "acme_msgs" / "msg"
    defs.mkdir(parents=True)
    (defs / "DriveState.msg").write_text(packaged_msg_definitions()[MSGTYPES["mode"]])
    r = cli("extract", rec, "-o", tmp_path / "ds", "--workers", "1", "--msg-dir",
            tmp_path / "defs")
    assert r.code == 0, r
    group = only_shard(tmp_path / "ds")
    assert group.attrs[names.ATTR_N_SAMPLES] == full_samples["mcap_cdr"]
    assert group.attrs[names.ATTR_TOPICS]["mode"]["type"] == custom


def test_empty_recordings(tmp_path: Path, cli: Cli) -> None:
    topics = {c.TOPICS_BY_ROLE[r]: MSGTYPES[r] for r in ("camera", "lidar", "plan", "mode")}
    silent = c.write_bag(tmp_path / "silent.bag", [], topics=topics)
    nothing = c.write_bag(tmp_path / "nothing.bag", [])
    for bag in (silent, nothing):
        r = cli("extract", bag, "-o", tmp_path / "ds", "--workers", "1")
        assert r.code == errors.EmptyRecordingError.exit_code, (bag, r)
        line = r.error_line()
        assert bag.name in line and "holds no messages" in line, line
        if bag is silent:  # the topics it declares, each with its count
            for topic, msgtype in topics.items():
                assert f"{topic} ({msgtype}, 0)" in line, line
        r = cli("inspect", bag)
        assert r.code == 0, r
    assert not complete_shards(tmp_path / "ds")
    empty = tmp_path / "zero.bag"
    empty.write_bytes(b"")
    r = cli("extract", empty, "-o", tmp_path / "ds")
    assert r.code == errors.NotARecordingError.exit_code
    assert "zero.bag: file is empty" in r.error_line()


def test_config_failing_its_schema_lists_every_problem(tmp_path: Path, synthetic: Synthetic,
                                                       cli: Cli) -> None:
    config = tmp_path / "bad.toml"
    config.write_text(
        '[sampling]\nrate_hz = "fast"\nhorizon = 0\n'
        "[topics.lidar]\nn_beam = 1081\n"
        '[output]\ncompressor = "gzip"\n'
    )
    for command in ("extract", "inspect"):
        r = cli(command, synthetic.bag, "--config", config)
        assert r.code == errors.ConfigError.exit_code
        line = r.error_line()
        assert "bad.toml: 4 problem(s)" in line, line
        for part in ("sampling.rate_hz", "sampling.horizon", "n_beam", "output.compressor",
                     "'fast'", "gzip"):
            assert part in line, line

