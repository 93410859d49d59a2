"""Extraction of hand-built ROS1 bags: alignment, labels, projection, drops, the index."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import zarr
from bags import CAMERA, MODE, MS, PLAN, T0, BagSpec, S, level_to_frame, plan_xy, write_bag

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.errors import EmptyRecordingError, TopicError
from paad_data.extraction.run import extract
from paad_data.render.projection import render_path_image
from paad_data.store import layout
from paad_data.store.frames import decode_frames


def one_shard(dataset: Path):
    shards = sorted(layout.shards_dir(dataset).glob("*.zarr"))
    assert len(shards) == 1
    return zarr.open_group(str(shards[0]), mode="r")


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    root = tmp_path_factory.mktemp("plain")
    bag = write_bag(root / "plain.bag", BagSpec(duration_s=12, manual=[(8.0, 9.0)]))
    dataset = root / "ds"
    result = extract([bag], dataset)
    return bag, dataset, result


def test_shard_arrays_have_the_documented_shapes(plain) -> None:
    _, dataset, (result,) = plain
    g = one_shard(dataset)
    n = result.n_samples
    assert n > 10
    assert g[names.ARR_IMAGE].shape == (n,)  # output.image = "source": one JPEG each
    assert g[names.ARR_IMAGE].dtype == object
    assert decode_frames(g[names.ARR_IMAGE][:]).shape == (n, 240, 320, 3)
    assert g[names.ARR_PATH_IMAGE].shape == (n, 128, 320)
    assert g[names.ARR_PATH_XY].shape == (n, 9, 2)
    assert g[names.ARR_PATH_XY].dtype == np.float32
    assert g[names.ARR_LIDAR].shape == (n, 1081)
    assert g[names.ARR_LABEL].shape == (n, 10)
    assert g[names.ARR_STAMP].dtype == np.int64
    assert g.attrs[names.ATTR_N_SAMPLES] == n
    assert g.attrs[names.ATTR_DAY] == "2022-04-15"
    assert g.attrs[names.ATTR_CONFIG_HASH] == ExtractConfig().sha256()


def test_camera_frame_is_the_latest_not_after_the_tick(plain) -> None:
    _, dataset, _ = plain
    g = one_shard(dataset)
    stamps = g[names.ARR_STAMP][:]
    images = decode_frames(g[names.ARR_IMAGE][:])
    period = int(S / 30)
    for stamp, img in zip(stamps, images, strict=True):
        # Frame i is stamped T0 + 5 ms + i * period (received 30 ms later).
        latest = (stamp - T0 - 5 * MS) // period
        assert level_to_frame(float(img.mean())) == latest % 28
    assert (images[0, 0, 0] == images[0, 100, 200]).all()


def test_path_image_is_the_projection_of_the_latest_plan(plain) -> None:
    _, dataset, _ = plain
    g = one_shard(dataset)
    stamps = g[names.ARR_STAMP][:]
    xy = g[names.ARR_PATH_XY][:]
    pimg = g[names.ARR_PATH_IMAGE][:]
    for i, stamp in enumerate(stamps):
        plan_stamp = T0 + 7 * MS + ((stamp - T0 - 7 * MS) // (100 * MS)) * 100 * MS
        want = plan_xy(int(plan_stamp))[:9].astype(np.float32)
        np.testing.assert_array_equal(xy[i], want)
        np.testing.assert_array_equal(pimg[i], render_path_image(want))
    assert pimg.max() == 255


def test_lidar_non_finite_ranges_become_range_max(plain) -> None:
    _, dataset, _ = plain
    lidar = one_shard(dataset)[names.ARR_LIDAR][:]
    assert np.isfinite(lidar).all()
    assert (lidar[:, ::100] == 10.0).all()
    assert lidar[0, 1] == pytest.approx(0.5 + 2.5 / 1080)


def test_labels_follow_the_disengagement(plain) -> None:
    _, dataset, (result,) = plain
    g = one_shard(dataset)
    stamps = g[names.ARR_STAMP][:]
    labels = g[names.ARR_LABEL][:]
    d = T0 + 1 * MS + 80 * 100 * MS  # first manual mode message, at 8.0 s + 1 ms
    for stamp, label in zip(stamps, labels, strict=True):
        if stamp >= d:
            assert stamp >= T0 + 9 * S  # manual ticks are dropped
            continue
        want = [int(stamp + round(k * S / 3) >= d) for k in range(10)]
        assert label.tolist() == want
    assert labels.any()
    assert result.drops["not_autonomous"] == 3
    assert result.drops["censored_end"] > 0


def test_index_agrees_with_the_shards(plain) -> None:
    bag, dataset, (result,) = plain
    table = pq.read_table(layout.index_path(dataset))
    assert table.column_names == [*names.INDEX_COLUMNS, names.COL_HEALTH]
    g = one_shard(dataset)
    labels = g[names.ARR_LABEL][:]
    assert table.num_rows == result.n_samples
    assert table[names.COL_STAMP].to_numpy().tolist() == g[names.ARR_STAMP][:].tolist()
    assert table[names.COL_ROW].to_numpy().tolist() == list(range(result.n_samples))
    assert table[names.COL_ANOMALOUS].to_numpy().tolist() == labels.any(axis=1).tolist()
    first = table[names.COL_FIRST_FAILURE].to_numpy()
    for row, label in enumerate(labels):
        assert first[row] == (int(np.argmax(label)) if label.any() else -1)
    assert set(table[names.COL_RECORDING].to_pylist()) == {bag.name}
    assert set(table[names.COL_SHARD].to_pylist()) == {result.shard}


def test_starting_in_manual_and_two_close_disengagements(tmp_path) -> None:
    spec = BagSpec(duration_s=14, manual=[(0.0, 3.0), (6.0, 6.5), (7.0, 8.0)])
    bag = write_bag(tmp_path / "m.bag", spec)
    extract([bag], tmp_path / "ds")
    g = one_shard(tmp_path / "ds")
    stamps = g[names.ARR_STAMP][:]
    labels = g[names.ARR_LABEL][:]
    assert stamps.min() >= T0 + 3 * S  # nothing from the manual start
    d1, d2 = T0 + 1 * MS + 60 * 100 * MS, T0 + 1 * MS + 70 * 100 * MS
    for stamp, label in zip(stamps, labels, strict=True):
        d = d1 if stamp < d1 else d2
        if stamp >= d2:
            continue
        assert label.tolist() == [int(stamp + round(k * S / 3) >= d) for k in range(10)]
    between = (stamps > d1) & (stamps < d2)
    assert between.any()  # re-engaged at 6.5 s: samples labelled by the second one


def test_reaction_time_shifts_labels(tmp_path) -> None:
    bag = write_bag(tmp_path / "r.bag", BagSpec(duration_s=12, manual=[(8.0, 12.0)]))
    base = ExtractConfig()
    cfg = dataclasses.replace(base, sampling=dataclasses.replace(base.sampling, reaction_s=1.0))
    extract([bag], tmp_path / "a")
    extract([bag], tmp_path / "b", cfg)
    a = one_shard(tmp_path / "a")[names.ARR_LABEL][:]
    b = one_shard(tmp_path / "b")[names.ARR_LABEL][:]
    assert len(a) == len(b)
    # One second earlier is three steps at 3 Hz.
    assert (a.sum(axis=1) + 3 >= b.sum(axis=1)).all()
    assert (b.sum(axis=1) > a.sum(axis=1)).any()
    np.testing.assert_array_equal(b[:, :-3][b.sum(axis=1) < 10], a[:, 3:][b.sum(axis=1) < 10])


def test_stale_camera_drops_ticks(tmp_path) -> None:
    bag = write_bag(tmp_path / "g.bag", BagSpec(duration_s=12, camera_gaps=[(3.0, 5.0)]))
    (result,) = extract([bag], tmp_path / "ds")
    stamps = one_shard(tmp_path / "ds")[names.ARR_STAMP][:]
    assert result.drops["stale_camera"] >= 5
    gap = (stamps > T0 + int(3.3 * S)) & (stamps < T0 + 5 * S)
    assert not gap.any()


def test_undecodable_frame_falls_back_to_a_fresh_earlier_one(tmp_path) -> None:
    # The grid starts with the plan at T0 + 7 ms. The tick 1 s later uses frame 30, which is
    # garbage; frame 29 is 33 ms older.
    bag = write_bag(tmp_path / "b.bag", BagSpec(duration_s=8, bad_frames={30, 60, 59}))
    (result,) = extract([bag], tmp_path / "ds")
    g = one_shard(tmp_path / "ds")
    stamps = g[names.ARR_STAMP][:].tolist()
    images = decode_frames(g[names.ARR_IMAGE][:])
    tick = T0 + 7 * MS + S
    assert level_to_frame(float(images[stamps.index(tick)].mean())) == 29 % 28
    tick2 = T0 + 7 * MS + 2 * S
    assert level_to_frame(float(images[stamps.index(tick2)].mean())) == 58 % 28
    assert result.skips["undecodable_image"] == 3


def test_damaged_plans_and_lidar_are_skipped_and_counted(tmp_path) -> None:
    bag = write_bag(tmp_path / "p.bag", BagSpec(duration_s=8, short_plan_at={5, 6}))
    (result,) = extract([bag], tmp_path / "ds")
    assert result.skips["damaged_plan"] == 2
    bag2 = write_bag(tmp_path / "l.bag", BagSpec(duration_s=8, n_beams=1000))
    with pytest.raises(EmptyRecordingError, match=r"lidar.*wrong_beam_count 320"):
        extract([bag2], tmp_path / "ds2")
    base = ExtractConfig()
    lidar = dataclasses.replace(base.topics.lidar, on_wrong_beams="resample")
    cfg = dataclasses.replace(base, topics=dataclasses.replace(base.topics, lidar=lidar))
    (res2,) = extract([bag2], tmp_path / "ds3", cfg)
    assert res2.n_samples > 0
    assert res2.skips["resampled_beams"] > 0
    assert one_shard(tmp_path / "ds3")[names.ARR_LIDAR].shape[1] == 1081


def test_topic_found_by_type_and_missing_topic(tmp_path, caplog) -> None:
    bag = write_bag(tmp_path / "t.bag", BagSpec(duration_s=6, topics={"camera": "/cam"}))
    (result,) = extract([bag], tmp_path / "ds")
    assert result.n_samples > 0
    assert one_shard(tmp_path / "ds").attrs[names.ATTR_TOPICS]["camera"]["topic"] == "/cam"
    assert "using /cam" in caplog.text
    bag2 = write_bag(tmp_path / "u.bag", BagSpec(duration_s=6, topics={"plan": MODE + "2"}))
    base = ExtractConfig()
    plan = dataclasses.replace(base.topics.plan, topic=CAMERA)
    cfg = dataclasses.replace(base, topics=dataclasses.replace(base.topics, plan=plan))
    with pytest.raises(TopicError, match="has type sensor_msgs/msg/CompressedImage"):
        extract([bag2], tmp_path / "ds2", cfg)
    mode = dataclasses.replace(base.topics.mode, topic="/nope")
    bag3 = write_bag(tmp_path / "v.bag", BagSpec(duration_s=6, topics={"mode": "/m", "plan": PLAN}))
    cfg3 = dataclasses.replace(base, topics=dataclasses.replace(base.topics, mode=mode))
    # Found by type: the only Terrabot topic is /m.
    (r3,) = extract([bag3], tmp_path / "ds3", cfg3)
    assert r3.n_samples > 0


def test_resized_camera_frames(tmp_path) -> None:
    bag = write_bag(tmp_path / "big.bag", BagSpec(duration_s=6, image_size=(640, 480)))
    (result,) = extract([bag], tmp_path / "ds")
    stored = one_shard(tmp_path / "ds")[names.ARR_IMAGE][:]
    assert stored.shape == (result.n_samples,)
    # Each resized frame is encoded once, as a 320 x 240 JPEG (the exact bytes, at
    # output.jpeg_quality: tests/store/test_frames.py).
    from paad_data.store.frames import frame_size

    assert {frame_size(b) for b in stored} == {(320, 240)}
    assert all(b[:2] == b"\xff\xd8" for b in stored)
    raw = dataclasses.replace(ExtractConfig(), output=dataclasses.replace(
        ExtractConfig().output, image="raw"))
    (result,) = extract([bag], tmp_path / "raw", raw)
    assert one_shard(tmp_path / "raw")[names.ARR_IMAGE].shape == (result.n_samples, 240, 320, 3)


def test_a_mode_field_the_type_lacks_names_the_file_and_the_fields(tmp_path) -> None:
    bag = write_bag(tmp_path / "f.bag", BagSpec(duration_s=4))
    base = ExtractConfig()
    mode = dataclasses.replace(base.topics.mode, field="drive_modd")
    cfg = dataclasses.replace(base, topics=dataclasses.replace(base.topics, mode=mode))
    with pytest.raises(TopicError, match=r"f\.bag: topic .*no field 'drive_modd'") as err:
        extract([bag], tmp_path / "ds", cfg)
    assert "drive_mode" in str(err.value) and "\n" not in str(err.value)


def test_a_mode_field_that_holds_no_number_names_its_value(tmp_path) -> None:
    bag = write_bag(tmp_path / "f.bag", BagSpec(duration_s=4))
    base = ExtractConfig()
    mode = dataclasses.replace(base.topics.mode, field="header.frame_id")
    cfg = dataclasses.replace(base, topics=dataclasses.replace(base.topics, mode=mode))
    with pytest.raises(TopicError, match=r"f\.bag: topic .*topics\.mode\.field "
                                         r"'header\.frame_id' holds '' \(str\)") as err:
        extract([bag], tmp_path / "ds", cfg)
    assert "\n" not in str(err.value) and not (tmp_path / "ds").exists()
