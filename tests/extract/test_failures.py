"""The local executor: a failing recording does not stop the others (as with Dask)."""

from __future__ import annotations

import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from bags import BagSpec, write_bag

from paad_data import names
from paad_data.errors import EmptyRecordingError, IncompleteRunError
from paad_data.extraction.run import extract
from paad_data.store import layout


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("bags")
    good_a = write_bag(root / "a.bag", BagSpec(duration_s=5))
    bad = write_bag(root / "bad.bag", BagSpec(duration_s=3, n_beams=320))  # every tick dropped
    good_b = write_bag(root / "b.bag", BagSpec(duration_s=4))
    return good_a, bad, good_b


@pytest.mark.parametrize("workers", [1, 2])
def test_others_complete_and_each_failure_is_listed(bags: tuple[Path, Path, Path],
                                                    tmp_path: Path, workers: int) -> None:
    good_a, bad, good_b = bags
    ds = tmp_path / "ds"
    with pytest.raises(IncompleteRunError, match=r"1 of 3 recording\(s\) failed") as caught:
        extract([good_a, bad, good_b], ds, workers=workers)
    err = caught.value
    assert err.exit_code == 14
    assert [r.recording for r in err.completed] == [good_a, good_b]  # type: ignore[attr-defined]
    (failure,) = err.failed
    assert failure.recording == bad  # type: ignore[attr-defined]
    assert "EmptyRecordingError" in failure.error  # type: ignore[attr-defined]
    assert "wrong_beam_count" in failure.error  # type: ignore[attr-defined]
    assert str(bad) in str(err)
    index = pq.read_table(layout.index_path(ds))
    assert set(index[names.COL_RECORDING].to_pylist()) == {"a.bag", "b.bag"}
    again = extract([good_a, good_b], ds, workers=workers)
    assert all(r.up_to_date for r in again)


def test_one_recording_raises_its_own_error(bags: tuple[Path, Path, Path],
                                            tmp_path: Path) -> None:
    _, bad, _ = bags
    with pytest.raises(EmptyRecordingError, match="wrong_beam_count"):
        extract([bad], tmp_path / "ds", workers=1)
    assert not (tmp_path / "ds").exists()  # a failed first extraction leaves no dataset
    good, _, _ = bags
    extract([good], tmp_path / "ds", workers=1)
    with pytest.raises(EmptyRecordingError, match="wrong_beam_count"):
        extract([bad], tmp_path / "ds", workers=1)
    assert layout.index_path(tmp_path / "ds").is_file()  # a later one keeps the dataset


def test_cli_exits_incomplete_and_lists_the_failure(
        bags: tuple[Path, Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from paad_data.cli.main import run

    good_a, bad, _ = bags
    ds = tmp_path / "ds"
    for given, code in (([good_a, bad], IncompleteRunError.exit_code),
                        ([bad], EmptyRecordingError.exit_code)):
        monkeypatch.setattr(sys, "argv", ["paad-data", "extract", *map(str, given), "-o",
                                          str(ds), "--workers", "1"])
        with pytest.raises(SystemExit) as caught:
            run()
        assert caught.value.code == code
        out = capsys.readouterr()
        if len(given) == 2:
            assert f"{good_a}: extracted:" in out.out
            assert f"{bad}: failed: EmptyRecordingError" in out.err
            assert "1 of 2 recording(s) failed" in out.err
        else:
            assert "wrong_beam_count" in out.err and "failed:" not in out.err


def test_scans_of_another_beam_count_are_named_with_the_setting_to_change(
        bags: tuple[Path, Path, Path], tmp_path: Path) -> None:
    _, bad, _ = bags
    with pytest.raises(EmptyRecordingError) as err:
        extract([bad], tmp_path / "ds", workers=1)
    text = str(err.value)
    assert "the LaserScans have 320 ranges" in text and "n_beams is 1081" in text
    assert 'on_wrong_beams = "resample"' in text and "\n" not in text


def test_a_recording_shorter_than_the_horizon_says_so(tmp_path: Path) -> None:
    short = write_bag(tmp_path / "short.bag", BagSpec(duration_s=3))
    with pytest.raises(EmptyRecordingError, match=r"short\.bag: no samples from \d+ ticks: "
                       r"the recording is 3\.0 s long, and each datapoint needs its "
                       r"10-step horizon \(3\.3 s\)"):
        extract([short], tmp_path / "ds", workers=1)


def test_resampled_scans_are_reported_as_kept_not_skipped(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    import dataclasses
    import logging

    from paad_data.config import ExtractConfig

    bad = write_bag(tmp_path / "narrow.bag", BagSpec(duration_s=5, n_beams=320))
    base = ExtractConfig()
    lidar = dataclasses.replace(base.topics.lidar, on_wrong_beams="resample")
    config = dataclasses.replace(base, topics=dataclasses.replace(base.topics, lidar=lidar))
    with caplog.at_level(logging.WARNING):
        (result,) = extract([bad], tmp_path / "ds", config, workers=1)
    assert result.skips["resampled_beams"] > 0
    (line,) = [r.getMessage() for r in caplog.records if "the shard's skips" in r.getMessage()]
    assert f"counted, kept: resampled_beams {result.skips['resampled_beams']}" in line
    assert "skipped damaged messages" not in line


def _dataset_with_a_damaged_shard(good: Path, ds: Path) -> str:
    """``ds`` holding ``good``'s shard with its label chunk files removed; the shard."""
    from paad_data.store.index import complete_shards

    extract([good], ds, workers=1)
    (shard,) = complete_shards(ds)
    for chunk in (layout.shard_path(ds, shard) / names.ARR_LABEL / "c").rglob("*"):
        if chunk.is_file():
            chunk.unlink()
    return shard


def test_a_damaged_shard_met_while_rebuilding_the_index_is_named(
        bags: tuple[Path, Path, Path], tmp_path: Path) -> None:
    from paad_data.errors import ChunkError

    good_a, _, good_b = bags
    ds = tmp_path / "ds"
    shard = _dataset_with_a_damaged_shard(good_a, ds)
    with pytest.raises(ChunkError, match=rf"{shard}\.zarr: array label: .*--force` rewrites "
                       rf".*while rebuilding .*index\.parquet\)") as err:
        extract([good_b], ds, workers=1)
    assert "\n" not in str(err.value)


def test_the_runs_own_failures_come_before_a_damaged_shard_of_the_index(
        bags: tuple[Path, Path, Path], tmp_path: Path) -> None:
    good_a, bad, good_b = bags
    ds = tmp_path / "ds"
    _dataset_with_a_damaged_shard(good_a, ds)
    with pytest.raises(IncompleteRunError, match=r"1 of 2 recording\(s\) failed"):
        extract([good_b, bad], ds, workers=1)
