"""`paad-data validate`: each invariant broken on purpose is reported, all at once."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import zarr
from paad_data.cli.main import run
from split_synthetic import SynthDataset, build_dataset

from paad_data import names
from paad_data.errors import DatasetError
from paad_data.splitting import SplitRequest, split_dataset
from paad_data.store.layout import index_path, shard_path, split_dir
from paad_data.store.validate import array_checksums, validate_dataset


def cli(monkeypatch: pytest.MonkeyPatch, *args: str) -> int:
    monkeypatch.setattr(sys, "argv", ["paad-data", *args])
    try:
        run()
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def rewrite_array(ds: SynthDataset, shard: str, name: str, data: np.ndarray) -> None:
    """Replace one array through zarr, writing every chunk as the shard writer does (zarr
    leaves out chunks of fill values by default: validate would report them missing)."""
    group = zarr.open_group(str(shard_path(ds.root, shard)), mode="a")
    chunk = group[name].chunks[0]
    group.create_array(name, shape=data.shape, dtype=data.dtype,
                       chunks=(chunk, *data.shape[1:]), overwrite=True,
                       config={"write_empty_chunks": True})[...] = data


def read_array(ds: SynthDataset, shard: str, name: str) -> np.ndarray:
    return zarr.open_group(str(shard_path(ds.root, shard)), mode="r")[name][...]


def rewrite_index(ds: SynthDataset, column: str, values: list[object]) -> None:
    table = pq.read_table(index_path(ds.root))
    i = table.schema.get_field_index(column)
    table = table.set_column(i, column, pa.array(values, table.schema.field(column).type))
    pq.write_table(table, index_path(ds.root))


def test_clean_dataset_and_split_pass(
    small_dataset: SynthDataset, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    split_dataset(small_dataset.root, SplitRequest(folds=True, name="loo"))
    report = validate_dataset(small_dataset.root)
    assert report.problems == [] and report.warnings == []
    assert report.shards == len(small_dataset.shards)
    assert report.samples == small_dataset.index.num_rows
    assert report.split_folders == ["default", "loo/fold-2021-06-01", "loo/fold-2021-06-02",
                                    "loo/fold-2021-06-03"]
    assert cli(monkeypatch, "validate", str(small_dataset.root)) == 0
    assert "ok" in capsys.readouterr().out


def test_shape_dtype_and_label_problems_are_all_gathered(
    small_dataset: SynthDataset, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    a, b, c = small_dataset.shards[:3]
    lidar = read_array(small_dataset, a, names.ARR_LIDAR)
    rewrite_array(small_dataset, a, names.ARR_LIDAR, lidar[:-1])  # one sample short
    rewrite_array(small_dataset, b, names.ARR_LIDAR,
                  read_array(small_dataset, b, names.ARR_LIDAR).astype(np.float64))
    label = read_array(small_dataset, c, names.ARR_LABEL)
    label[3] = 0
    label[3, 2] = 1  # 0 0 1 0 0 ...: not monotone
    rewrite_array(small_dataset, c, names.ARR_LABEL, label)

    problems = validate_dataset(small_dataset.root).problems
    text = "\n".join(problems)
    assert f"{a}.zarr: arrays disagree on the sample count" in text
    assert f"{b}.zarr/lidar: dtype float64, expected float32" in text
    assert f"{c}.zarr/label: not monotone within the horizon (1 then 0) at row(s) 3" in text
    # Index rows of the two unusable shards, and the changed label's anomalous/first step.
    assert text.count("point at a missing or invalid shard") == 2
    assert f"shard {c}: first_failure_step (recomputed from label)" in text

    assert cli(monkeypatch, "validate", str(small_dataset.root)) == DatasetError.exit_code
    err = capsys.readouterr().err
    assert err.count("problem:") == len(problems) >= 5
    assert "Traceback" not in err


def test_index_disagreements(small_dataset: SynthDataset) -> None:
    index = small_dataset.index
    n = index.num_rows
    anomalous = index[names.COL_ANOMALOUS].to_pylist()
    anomalous[0] = not anomalous[0]
    rewrite_index(small_dataset, names.COL_ANOMALOUS, anomalous)
    stamps = index[names.COL_STAMP].to_pylist()
    stamps[1] += 1
    rewrite_index(small_dataset, names.COL_STAMP, stamps)
    rows = index[names.COL_ROW].to_pylist()
    rows[n - 1] = 999
    rewrite_index(small_dataset, names.COL_ROW, rows)
    text = "\n".join(validate_dataset(small_dataset.root).problems)
    first, last = index[names.COL_SHARD][0].as_py(), index[names.COL_SHARD][n - 1].as_py()
    assert (f"shard {first}: anomalous (recomputed from label) disagrees with the shard "
            "at row(s) 0") in text
    assert f"shard {first}: stamp_ns disagrees with the shard at row(s) 1" in text
    assert f"shard {last}: row(s) 999 beyond its" in text


def test_missing_shard_and_temporary_shard(small_dataset: SynthDataset) -> None:
    gone = small_dataset.shards[0]
    shutil.rmtree(shard_path(small_dataset.root, gone))
    tmp_name = f"{names.TMP_PREFIX}{small_dataset.shards[1]}"
    shutil.copytree(shard_path(small_dataset.root, small_dataset.shards[1]),
                    shard_path(small_dataset.root, tmp_name))
    report = validate_dataset(small_dataset.root)
    assert any(f"shard {gone}:" in p and "missing or invalid" in p for p in report.problems)
    assert len(report.problems) == 1
    assert [w for w in report.warnings if tmp_name in w and "not counted" in w]
    # An index that counts the temporary shard as data is a problem.
    shards = small_dataset.index[names.COL_SHARD].to_pylist()
    rewrite_index(small_dataset, names.COL_SHARD,
                  [tmp_name if s == small_dataset.shards[1] else s for s in shards])
    report = validate_dataset(small_dataset.root)
    assert any("temporary shard is counted as data" in p for p in report.problems)


def test_split_files_problems(small_dataset: SynthDataset) -> None:
    folder = split_dataset(small_dataset.root, SplitRequest(test_count=1)).folder
    train = pq.read_table(folder / "train.parquet")
    test = pq.read_table(folder / "test.parquet")
    leak = train.slice(0, 1)
    ghost = train.slice(1, 1).set_column(
        train.schema.get_field_index(names.COL_ROW), names.COL_ROW, pa.array([500], pa.int64()))
    pq.write_table(pa.concat_tables([test, leak, ghost]), folder / "test.parquet")
    text = "\n".join(validate_dataset(small_dataset.root).problems)
    leaked_day = leak[names.COL_DAY][0].as_py()
    assert f"day(s) {leaked_day} in both test and train" in text
    assert "test.parquet: 1 row(s) reference samples not in the index" in text


def test_dataset_json_version_and_missing_index(small_dataset: SynthDataset) -> None:
    (small_dataset.root / names.DATASET_META_FILE).write_text(json.dumps({"format_version": 99}))
    index_path(small_dataset.root).unlink()
    text = "\n".join(validate_dataset(small_dataset.root).problems)
    assert "format version 99, expected 3 (or 2" in text
    assert "index.parquet: missing" in text


def test_checksums_compare_decoded_contents(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    kw = {"days": ("2021-06-01", "2021-06-02"), "samples": 10, "seed": 4}
    one = build_dataset(tmp_path / "one", chunk=3, **kw)
    two = build_dataset(tmp_path / "two", chunk=7, **kw)  # other chunks, same contents
    sums_one, sums_two = array_checksums(one.root), array_checksums(two.root)
    assert sums_one == sums_two
    assert set(sums_one[one.shards[0]]) == set(names.SHARD_ARRAYS)
    lidar = read_array(two, two.shards[0], names.ARR_LIDAR)
    lidar[4, 100] += 0.5
    rewrite_array(two, two.shards[0], names.ARR_LIDAR, lidar)
    changed = array_checksums(two.root)
    diff = [(s, a) for s in sums_one for a in sums_one[s]
            if sums_one[s][a]["sha256"] != changed[s][a]["sha256"]]
    assert diff == [(two.shards[0], names.ARR_LIDAR)]

    assert cli(monkeypatch, "validate", str(one.root), "--checksums", "--json") == 0
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] is True
    assert data["checksums"] == json.loads(json.dumps(sums_one))
    assert cli(monkeypatch, "validate", str(one.root), "--checksums") == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "/" in ln and "ok" not in ln]
    assert len(lines) == len(one.shards) * len(names.SHARD_ARRAYS)
    assert lines[0].split()[0] == sums_one[one.shards[0]][names.ARR_IMAGE]["sha256"]


def test_no_dataset_folder(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no dataset folder"):
        validate_dataset(tmp_path / "nothing")


def test_default_split_folder_is_checked(small_dataset: SynthDataset) -> None:
    folder = split_dataset(small_dataset.root, SplitRequest(test_count=1)).folder
    assert folder == split_dir(small_dataset.root)
    val = pq.read_table(folder / "test.parquet")
    flip = val.schema.get_field_index(names.COL_FLIP)
    val = val.set_column(flip, names.COL_FLIP, pa.array([True] * val.num_rows))
    pq.write_table(val, folder / "test.parquet")
    text = "\n".join(validate_dataset(small_dataset.root).problems)
    assert "mirrored rows in the test split" in text
