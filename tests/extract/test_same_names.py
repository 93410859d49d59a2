"""Recordings that share a file name, a recording reached twice, and copies of one."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from paad_data.extraction.run import extract
from paad_data.extraction.shard import _tmp_shard
from paad_data.recording import find_recordings
from paad_data.store.index import complete_shards
from tests.extract.bags import BagSpec, write_bag


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("names")
    (root / "a").mkdir()
    (root / "b").mkdir()
    a = write_bag(root / "a" / "run.bag", BagSpec(duration_s=6.0))
    b = write_bag(root / "b" / "run.bag", BagSpec(duration_s=7.0))
    return a, b


def test_same_named_recordings_get_their_own_temporary_shards(two_runs, tmp_path) -> None:
    a, b = two_runs
    assert _tmp_shard(tmp_path, a) != _tmp_shard(tmp_path, b)
    assert _tmp_shard(tmp_path, a) == _tmp_shard(tmp_path, a.parent / ".." / "a" / "run.bag")


def test_same_named_recordings_extract_side_by_side_in_parallel(two_runs, tmp_path) -> None:
    a, b = two_runs
    for attempt in range(3):  # the collision was a race: give it its chances
        ds = tmp_path / f"ds{attempt}"
        results = extract([a, b], ds, workers=2)
        assert len(results) == 2 and len(complete_shards(ds)) == 2
        assert sorted(r.n_samples for r in results) == sorted(
            r.n_samples for r in (*extract([a], tmp_path / f"a{attempt}", workers=1),
                                  *extract([b], tmp_path / f"b{attempt}", workers=1)))


def test_a_recording_reached_twice_is_listed_once(two_runs, tmp_path) -> None:
    a, _ = two_runs
    link = tmp_path / "link.bag"
    link.symlink_to(a)
    found = find_recordings([a, a.parent / ".." / "a" / "run.bag", link, a.parent])
    assert found == [a]


def test_copies_of_one_recording_are_warned_about(two_runs, tmp_path, caplog) -> None:
    a, _ = two_runs
    copy = tmp_path / "copy.bag"
    copy.write_bytes(a.read_bytes())
    with caplog.at_level(logging.WARNING):
        extract([a, copy], tmp_path / "ds", workers=1)
    (text,) = [r.getMessage() for r in caplog.records if "same content" in r.getMessage()]
    assert "copy.bag-" in text and "run.bag-" in text and "2 times" in text


def test_an_identical_copy_under_the_same_name_is_not_extracted_twice(
        two_runs, tmp_path, caplog) -> None:
    from paad_data.store import layout

    a, _ = two_runs
    (tmp_path / "c").mkdir()
    copy = tmp_path / "c" / "run.bag"
    copy.write_bytes(a.read_bytes())
    ds = tmp_path / "ds"
    for _ in range(2):  # a rerun leaves the shard as it is (it used to flip to the copy)
        with caplog.at_level(logging.WARNING):
            first, second = extract([a, copy], ds, workers=1)
        (shard,) = complete_shards(ds)
        assert layout.shard_attrs(ds, shard)["recording"]["path"] == str(a.resolve())
        assert first.n_samples > 0 and not first.copy_of
        assert second.n_samples == 0 and second.copy_of == str(a.resolve())
    assert any("the same content as" in r.getMessage() for r in caplog.records)


def test_a_recording_moved_to_another_folder_is_not_taken_for_a_copy(two_runs, tmp_path
                                                                     ) -> None:
    from paad_data.store import layout

    a, _ = two_runs
    old = tmp_path / "old" / "run.bag"
    old.parent.mkdir()
    old.write_bytes(a.read_bytes())
    ds = tmp_path / "ds"
    extract([old], ds, workers=1)
    new = tmp_path / "new" / "run.bag"
    new.parent.mkdir()
    old.rename(new)
    (moved,) = extract([new], ds, workers=1)
    assert not moved.copy_of and moved.n_samples > 0
    (shard,) = complete_shards(ds)
    assert layout.shard_attrs(ds, shard)["recording"]["path"] == str(new.resolve())
