"""`paad-data split` end to end on the synthetic 7-day dataset."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from paad_data.cli.main import run
from split_synthetic import SEVEN_DAYS, SynthDataset, build_dataset

from paad_data import names
from paad_data.errors import DatasetError, SplitError, UsageError
from paad_data.store.layout import split_dir

SPLIT_COLUMNS = [*names.INDEX_COLUMNS, names.COL_HEALTH, names.COL_FLIP, names.COL_WEIGHT]


def cli(monkeypatch: pytest.MonkeyPatch, *args: str) -> int:
    """Run the paad-data entry point in-process; the exit code."""
    monkeypatch.setattr(sys, "argv", ["paad-data", *args])
    try:
        run()
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def read(folder: Path, split: str) -> pa.Table:
    return pq.read_table(folder / f"{split}.parquet")


def test_test_count_2_gives_disjoint_days_and_exact_counts(
    seven_days: SynthDataset, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "splits"
    code = cli(monkeypatch, "split", str(seven_days.root), "--by-day", "--test-count", "2",
               "-o", str(out))
    assert code == 0
    assert "train" in capsys.readouterr().out
    folder = out / names.DEFAULT_SPLIT_NAME
    train, test = read(folder, names.SPLIT_TRAIN), read(folder, names.SPLIT_TEST)
    assert train.column_names == SPLIT_COLUMNS
    train_days = set(train[names.COL_DAY].to_pylist())
    test_days = set(test[names.COL_DAY].to_pylist())
    assert test_days == set(SEVEN_DAYS[-2:])
    assert train_days == set(SEVEN_DAYS[:-2])
    assert not (folder / f"{names.SPLIT_VAL}.parquet").exists()

    summary = json.loads((folder / names.SPLIT_SUMMARY_FILE).read_text())
    index = seven_days.index
    day = np.asarray(index[names.COL_DAY].to_pylist())
    shard = np.asarray(index[names.COL_SHARD].to_pylist())
    anomalous = np.asarray(index[names.COL_ANOMALOUS].to_pylist())
    for split, days in ((names.SPLIT_TRAIN, SEVEN_DAYS[:-2]), (names.SPLIT_TEST, SEVEN_DAYS[-2:])):
        before = summary["splits"][split]["before"]
        mask = np.isin(day, days)
        assert before["datapoints"] == int(mask.sum())
        assert before["anomalous"] == int(anomalous[mask].sum())
        assert before["recordings"] == len(set(shard[mask].tolist()))
        for d in days:
            assert before["days"][d]["datapoints"] == int((day == d).sum())
            assert before["days"][d]["anomalous"] == int(anomalous[day == d].sum())
            assert before["days"][d]["recordings"] == len(set(shard[day == d].tolist()))
    # The test split is untouched; the after-counts are those of the written files.
    assert summary["splits"]["test"]["after"]["datapoints"] == test.num_rows == int(
        np.isin(day, SEVEN_DAYS[-2:]).sum())
    after = summary["splits"]["train"]["after"]
    assert after["datapoints"] == train.num_rows
    assert after["mirrored"] == sum(train[names.COL_FLIP].to_pylist())
    assert after["mirrored"] == summary["splits"]["train"]["before"]["anomalous"]
    assert not any(test[names.COL_FLIP].to_pylist())


def test_default_arguments_read_dataset_and_write_default(
    seven_days: SynthDataset, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shutil.copytree(seven_days.root, tmp_path / names.DEFAULT_DATASET_DIR)
    monkeypatch.chdir(tmp_path)
    assert cli(monkeypatch, "split", "--by-day") == 0
    folder = split_dir(Path(names.DEFAULT_DATASET_DIR))
    assert set(read(folder, names.SPLIT_TEST)[names.COL_DAY].to_pylist()) == set(SEVEN_DAYS[-2:])
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(names.TMP_PREFIX)]


def test_refusals_exit_with_their_codes(
    seven_days: SynthDataset, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    root, out = str(seven_days.root), str(tmp_path / "s")
    assert cli(monkeypatch, "split", root, "-o", out) == UsageError.exit_code  # no --by-day
    assert cli(monkeypatch, "split", root, "--by-day", "--test-days", "2021-06-02",
               "--val-days", "2021-06-02", "-o", out) == SplitError.exit_code
    assert cli(monkeypatch, "split", root, "--by-day", "--test-days", "1999-01-01",
               "-o", out) == SplitError.exit_code
    err = capsys.readouterr().err
    assert "1999-01-01" in err and "2021-06-07" in err and "Traceback" not in err
    assert cli(monkeypatch, "split", root, "--by-day", "--tz", "Nowhere/Land",
               "-o", out) == UsageError.exit_code
    assert not (tmp_path / "s").exists() or not any((tmp_path / "s").iterdir())


def test_other_format_version_or_columns_are_refused(fresh_dataset: SynthDataset) -> None:
    from paad_data.splitting import SplitRequest, split_dataset

    root = fresh_dataset.root
    meta = root / names.DATASET_META_FILE
    meta.write_text(json.dumps({"format_version": names.DATASET_FORMAT_VERSION + 1}))
    with pytest.raises(DatasetError, match="format version"):
        split_dataset(root, SplitRequest())
    meta.write_text(json.dumps({"format_version": names.DATASET_FORMAT_VERSION}))
    table = fresh_dataset.index.drop_columns([names.COL_RECORDING_START])
    pq.write_table(table, root / names.INDEX_FILE)
    with pytest.raises(DatasetError, match=names.COL_RECORDING_START):
        split_dataset(root, SplitRequest())


def test_only_one_day_is_refused(tmp_path: Path) -> None:
    from paad_data.splitting import SplitRequest, split_dataset

    ds = build_dataset(tmp_path / "d", days=("2021-06-01",), samples=8)
    with pytest.raises(SplitError, match="at least 2"):
        split_dataset(ds.root, SplitRequest())


def test_tz_and_config_overrides_move_recordings(tmp_path: Path) -> None:
    from paad_data.splitting import SplitRequest, split_dataset

    # Recordings start at 01:00 or 04:00 UTC: in Chicago (UTC-5 in June), the day before.
    over = {"rec-2021-06-03-0.bag": "2021-06-09"}
    ds = build_dataset(tmp_path / "d", days=SEVEN_DAYS[:4], samples=8, start_hour_utc=1,
                       overrides=over, seed=1)
    result = split_dataset(ds.root, SplitRequest(tz="America/Chicago", test_count=1))
    summary = result.summaries[""]
    assert summary == json.loads((result.folder / names.SPLIT_SUMMARY_FILE).read_text())
    assert summary["day_overrides"] == {"2021-06-03-0": "2021-06-09"}
    assert summary["splits"]["test"]["days"] == ["2021-06-09"]
    train = read(result.folder, names.SPLIT_TRAIN)
    expected = {
        str(np.datetime64(day[:10]) - 1) for shard, day in ds.day_of_shard.items()
        if shard != "2021-06-03-0"
    }
    assert "2021-05-31" in expected
    assert set(train[names.COL_DAY].to_pylist()) == expected
    # In UTC, only the override moves.
    utc = split_dataset(ds.root, SplitRequest(test_count=1, name="utc"))
    assert utc.summaries[""]["splits"]["test"]["days"] == ["2021-06-09"]
    assert set(read(utc.folder, names.SPLIT_TRAIN)[names.COL_DAY].to_pylist()) == {
        d for s, d in ds.day_of_shard.items() if s != "2021-06-03-0"}


def test_folds_one_folder_per_day(fresh_dataset: SynthDataset) -> None:
    from paad_data.splitting import SplitRequest, split_dataset

    result = split_dataset(fresh_dataset.root, SplitRequest(folds=True, name="loo"))
    subs = sorted(p.name for p in result.folder.iterdir() if p.is_dir())
    assert subs == [f"fold-{d}" for d in SEVEN_DAYS]
    for d in SEVEN_DAYS:
        test = read(result.folder / f"fold-{d}", names.SPLIT_TEST)
        train = read(result.folder / f"fold-{d}", names.SPLIT_TRAIN)
        assert set(test[names.COL_DAY].to_pylist()) == {d}
        assert d not in set(train[names.COL_DAY].to_pylist())
    top = json.loads((result.folder / names.SPLIT_SUMMARY_FILE).read_text())
    assert list(top["folds"]) == subs


def test_val_split_and_weights(fresh_dataset: SynthDataset) -> None:
    from paad_data.splitting import Balance, SplitRequest, split_dataset

    request = SplitRequest(test_days=("2021-06-01",), val_days=("2021-06-02",),
                           balance=Balance.WEIGHTS)
    result = split_dataset(fresh_dataset.root, request)
    val = read(result.folder, names.SPLIT_VAL)
    assert set(val[names.COL_DAY].to_pylist()) == {"2021-06-02"}
    assert set(val[names.COL_WEIGHT].to_pylist()) == {1.0}
    train = read(result.folder, names.SPLIT_TRAIN)
    w = np.asarray(train[names.COL_WEIGHT].to_pylist())
    a = np.asarray(train[names.COL_ANOMALOUS].to_pylist())
    assert train.num_rows == int(np.isin(fresh_dataset.index[names.COL_DAY].to_pylist(),
                                         SEVEN_DAYS[2:]).sum())
    np.testing.assert_allclose(w[a].sum(), w[~a].sum(), rtol=1e-5)


def test_the_cli_says_each_split_without_anomalies_once(tmp_path: Path) -> None:
    """One WARNING line per split (on stderr, as found), not a log line and a printed line,
    nor the balancing's own note about the same split."""
    import subprocess

    ds = build_dataset(tmp_path / "d", days=SEVEN_DAYS[:3], samples=10, failure_rate=0.0)
    done = subprocess.run([sys.executable, "-m", "paad_data", "split", str(ds.root), "--by-day"],
                          capture_output=True, text=True, check=False, timeout=120)
    assert done.returncode == 0, done.stderr
    said = [line for line in (done.stdout + done.stderr).splitlines()
            if "anomalous datapoint" in line]
    assert said == ["WARNING: train split (2021-06-01, 2021-06-02) has no anomalous datapoint",
                    "WARNING: test split (2021-06-03) has no anomalous datapoint"], said


def test_rerun_replaces_the_split_and_is_deterministic(fresh_dataset: SynthDataset) -> None:
    from paad_data.splitting import SplitRequest, split_dataset

    first = read(split_dataset(fresh_dataset.root, SplitRequest(seed=5)).folder, "train")
    again = read(split_dataset(fresh_dataset.root, SplitRequest(seed=5)).folder, "train")
    assert first.equals(again)
    parent = fresh_dataset.root / names.SPLITS_DIR
    assert [p.name for p in parent.iterdir()] == [names.DEFAULT_SPLIT_NAME]


def test_split_without_anomalies_warns(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from paad_data.splitting import SplitRequest, split_dataset

    ds = build_dataset(tmp_path / "d", days=SEVEN_DAYS[:3], samples=10, failure_rate=0.0)
    with caplog.at_level("WARNING"):
        result = split_dataset(ds.root, SplitRequest())
    summary = result.summaries[""]
    assert len(summary["warnings"]) == 2
    assert any("test split (2021-06-03) has no anomalous datapoint" in r.message
               for r in caplog.records)
    train = read(result.folder, names.SPLIT_TRAIN)
    in_train = np.isin(ds.index[names.COL_DAY].to_pylist(), SEVEN_DAYS[:2])
    assert train.num_rows == summary["splits"]["train"]["before"]["datapoints"] == in_train.sum()
    assert not any(train[names.COL_FLIP].to_pylist())
