"""import-paad / export-paad: the published CSV + images format, round trip and bad rows."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from hypothesis import given
from hypothesis import strategies as st
from paad_data.cli.main import app
from paad_set import make_rows, numbers, read_csv, write_set
from typer.testing import CliRunner

from paad_data import names
from paad_data.errors import DatasetError, UsageError
from paad_data.interop.exporter import export_paad
from paad_data.interop.importer import import_paad
from paad_data.interop.paad_csv import (
    RowError,
    format_floats,
    parse_floats,
    parse_row,
    reference_path_xy,
)
from paad_data.render.projection import render_path_image
from paad_data.store import layout
from paad_data.store.validate import validate_dataset


@pytest.fixture
def published(tmp_path):
    """A train CSV with PNG images and a test CSV with JPEG images."""
    src = tmp_path / "src"
    train = write_set(src, make_rows(37, seed=0))
    test = write_set(src, make_rows(11, seed=1, ext=".jpg"), "labeled_data_test.csv",
                     "images_test", seed=1)
    return train, test


def _assert_same_numbers(original: list[dict[str, str]], exported: list[dict[str, str]]) -> None:
    assert len(original) == len(exported)
    for a, b in zip(original, exported, strict=True):
        for column in ("pred_traj_x", "pred_traj_y", "lidar_scan"):
            np.testing.assert_array_equal(
                numbers(a[column]).astype(np.float32), numbers(b[column]).astype(np.float32),
                err_msg=column,
            )
        assert [int(v) for v in a["label"][1:-1].split(",")] == \
               [int(v) for v in b["label"][1:-1].split(",")]


def test_import_then_export_reproduces_the_csv_numbers_and_the_partition(published, tmp_path):
    (train_csv, train_images), (test_csv, test_images) = published
    dataset = tmp_path / "ds"
    first = import_paad(train_csv, train_images, dataset, split_name="train")
    second = import_paad(test_csv, test_images, dataset, split_name="test")
    assert (first.n_samples, second.n_samples) == (37, 11)
    assert first.n_anomalous == sum(1 for r in make_rows(37) if "1" in r["label"])
    report = validate_dataset(dataset)
    assert report.ok, report.problems
    assert report.split_folders == [names.PUBLISHED_SPLIT_NAME]
    folder = layout.split_dir(dataset, names.PUBLISHED_SPLIT_NAME)
    test = pq.read_table(folder / "test.parquet")  # the test split untouched
    assert test[names.COL_SHARD].to_pylist() == [second.shard] * 11
    assert test[names.COL_ROW].to_pylist() == list(range(11))
    assert not any(test[names.COL_FLIP].to_pylist())
    # The training split balanced as the reference loader balances the training CSV: each
    # anomaly and its mirror, every k-th normal, k = round(N / 2F) - 1 (at least 1).
    train = pq.read_table(folder / "train.parquet")
    anomalous = [("1" in r["label"]) for r in make_rows(37)]
    n_anom = sum(anomalous)
    k = max(1, round((37 - n_anom) / (2 * n_anom)) - 1)
    normals = [i for i, a in enumerate(anomalous) if not a][::k]
    want = sorted([(i, False) for i in normals]
                  + [(i, f) for i, a in enumerate(anomalous) if a for f in (False, True)])
    assert list(zip(train[names.COL_ROW].to_pylist(), train[names.COL_FLIP].to_pylist(),
                    strict=True)) == want
    assert set(train[names.COL_SHARD].to_pylist()) == {first.shard}
    # The CSVs come back from their shards' rows as imported (a CSV for the reference
    # trainer holds the unbalanced rows: its loader balances them itself).
    imported = pq.read_table(layout.index_path(dataset))
    for split, source_csv, source_images in (("train", train_csv, train_images),
                                             ("test", test_csv, test_images)):
        shard = first.shard if split == "train" else second.shard
        rows = imported.filter(pc.equal(imported[names.COL_SHARD], shard))
        rows = rows.append_column(names.COL_FLIP, pa.array([False] * rows.num_rows))
        split_file = tmp_path / f"{split}-as-imported.parquet"
        pq.write_table(rows, split_file)
        out = export_paad(dataset, tmp_path / "out", split_file=split_file)
        assert out.csv.name == f"labeled_data_{split}-as-imported.csv"
        original, exported = read_csv(source_csv), read_csv(out.csv)
        _assert_same_numbers(original, exported)
        for a, b in zip(original, exported, strict=True):
            # The imported files are stored and exported as they are: same name, same bytes.
            assert b["image_name"] == a["image_name"]
            assert ((out.images_dir / b["image_name"]).read_bytes()
                    == (source_images / a["image_name"]).read_bytes())
            np.testing.assert_array_equal(cv2.imread(str(source_images / a["image_name"])),
                                          cv2.imread(str(out.images_dir / b["image_name"])))


def test_imported_arrays_keep_the_file_and_render_the_reference_path(published, tmp_path):
    (train_csv, train_images), _ = published
    result = import_paad(train_csv, train_images, tmp_path / "ds")
    group = layout.open_shard(tmp_path / "ds", result.shard)
    xy = np.asarray(group[names.ARR_PATH_XY][:])
    rows = make_rows(37)
    assert xy[2, 8, 0] == np.float32(numbers(rows[2]["pred_traj_x"])[8]) < 0  # kept as written
    assert np.isnan(xy[0, 6:]).all() and np.isfinite(xy[0, :6]).all()  # 6-point path padded
    images = np.asarray(group[names.ARR_PATH_IMAGE][:])
    for i in (0, 1, 2):
        np.testing.assert_array_equal(images[i], render_path_image(reference_path_xy(xy[i])))
    assert not np.array_equal(images[2], render_path_image(xy[2]))  # |x| changes row 2
    stamps = np.asarray(group[names.ARR_STAMP][:])
    assert (np.diff(stamps) > 0).all()
    assert group.attrs[names.ATTR_DAY] == result.day == "1970-01-01"


def _corrupt(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    rows[1] = {**rows[1], "lidar_scan": rows[1]["lidar_scan"].replace("[", "", 1)}
    rows[4] = {**rows[4], "label": "[0, 0, 2, 1, 1, 1, 1, 1, 1, 1]"}
    rows[6] = {**rows[6], "pred_traj_y": "[0.1, x]"}
    return rows


def test_malformed_rows_are_all_reported_by_line(tmp_path):
    csv_path, images = write_set(tmp_path / "src", _corrupt(make_rows(9)))
    (images / "frame_0007.png").unlink()
    with pytest.raises(DatasetError) as err:
        import_paad(csv_path, images, tmp_path / "ds")
    message = str(err.value)
    # header is line 1, so row i is line i + 2
    for line in (3, 6, 8, 9):
        assert f"line {line}:" in message
    assert "4 row(s)" in message and "--skip-bad" in message
    assert "\n" not in message
    assert not (tmp_path / "ds").exists()  # a first import that fails leaves no dataset


def test_skip_bad_skips_and_counts(tmp_path):
    csv_path, images = write_set(tmp_path / "src", _corrupt(make_rows(9)))
    result = import_paad(csv_path, images, tmp_path / "ds", skip_bad=True)
    assert result.skipped_lines == (3, 6, 8)
    assert result.n_samples == 6
    attrs = layout.open_shard(tmp_path / "ds", result.shard).attrs.asdict()
    assert attrs[names.ATTR_SKIPS] == {"bad_row": 3}
    assert attrs[names.ATTR_SOURCE]["skipped_lines"] == [3, 6, 8]
    assert validate_dataset(tmp_path / "ds").ok


def test_missing_column_and_bad_split_name(tmp_path):
    csv_path, images = write_set(tmp_path / "src", make_rows(2))
    text = csv_path.read_text().replace("lidar_scan", "scan", 1)
    csv_path.write_text(text)
    with pytest.raises(DatasetError, match="lidar_scan"):
        import_paad(csv_path, images, tmp_path / "ds")
    with pytest.raises(UsageError, match="--split-name"):
        import_paad(csv_path, images, tmp_path / "ds", split_name="holdout")


def test_inputs_of_the_wrong_kind_are_named(tmp_path):
    csv_path, images = write_set(tmp_path / "src", make_rows(2))
    ds = tmp_path / "ds"
    with pytest.raises(UsageError) as err:
        import_paad(csv_path.parent, images, ds)
    assert str(err.value) == (f"{csv_path.parent} is a folder, not a CSV file; give "
                              f"{csv_path.parent}/{csv_path.name}")
    with pytest.raises(UsageError, match=rf"^{images} is a folder, not a CSV file; give the "
                                         r"published CSV \(labeled_data_\*.csv\)$"):
        import_paad(images, images, ds)
    with pytest.raises(UsageError, match=rf"^{csv_path} is a file, not an image folder"):
        import_paad(csv_path, csv_path, ds)
    parquet = tmp_path / "index.parquet"
    pq.write_table(pa.table({"x": list(range(1000))}), parquet)
    with pytest.raises(DatasetError) as err:
        import_paad(parquet, images, ds)
    assert str(err.value) == (f"{parquet}: not a text CSV file (bytes that are not UTF-8 in "
                              "its first line); give the published CSV (labeled_data_*.csv)")
    assert not ds.exists()
    text = csv_path.read_bytes()
    csv_path.write_bytes(text + b"\xff\xfe" * 10_000)  # text, then bytes that are not
    with pytest.raises(DatasetError, match=rf"^{csv_path}: not a text CSV file \(bytes that "
                                           r"are not UTF-8 after line \d+\)"):
        import_paad(csv_path, images, ds)
    assert not ds.exists()


def test_reimport_replaces_the_shard(published, tmp_path):
    (train_csv, train_images), _ = published
    import_paad(train_csv, train_images, tmp_path / "ds", split_name="train")
    rows = read_csv(train_csv)[:5]
    with train_csv.open("w", newline="") as dst:
        out = csv.DictWriter(dst, fieldnames=list(rows[0]))
        out.writeheader()
        out.writerows(rows)
    again = import_paad(train_csv, train_images, tmp_path / "ds", split_name="train")
    index = layout.read_index(tmp_path / "ds")
    assert index[names.COL_SHARD].to_pylist() == [again.shard] * 5


def test_export_writes_mirrored_rows_mirrored(published, tmp_path):
    (train_csv, train_images), _ = published
    dataset = tmp_path / "ds"
    result = import_paad(train_csv, train_images, dataset)
    index = layout.read_index(dataset)
    table = index.take(pa.array([0, 3, 3]))
    table = table.append_column(names.COL_FLIP, pa.array([False, False, True]))
    table = table.append_column(names.COL_WEIGHT, pa.array(np.ones(3, np.float32)))
    split = tmp_path / "train.parquet"
    pq.write_table(table, split)
    out = export_paad(dataset, tmp_path / "out", split_file=split)
    assert out.n_mirrored == 1
    rows = read_csv(out.csv)
    assert rows[2]["image_name"] == f"{result.shard}_000003_flip.png"
    np.testing.assert_array_equal(numbers(rows[2]["pred_traj_y"]), -numbers(rows[1]["pred_traj_y"]))
    np.testing.assert_array_equal(numbers(rows[2]["lidar_scan"]),
                                  numbers(rows[1]["lidar_scan"])[::-1])
    a = cv2.imread(str(out.images_dir / rows[1]["image_name"]))
    b = cv2.imread(str(out.images_dir / rows[2]["image_name"]))
    np.testing.assert_array_equal(a[:, ::-1], b)


def test_cli_import_export_and_error_line(published, tmp_path):
    (train_csv, train_images), _ = published
    runner = CliRunner()
    dataset = tmp_path / "ds"
    result = runner.invoke(app, ["import-paad", str(train_csv), str(train_images), "-o",
                                 str(dataset), "--split-name", "train"])
    assert result.exit_code == 0, result.output
    assert "37 datapoints" in result.stdout
    result = runner.invoke(app, ["export-paad", str(dataset), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    _assert_same_numbers(read_csv(train_csv), read_csv(tmp_path / "out" / "labeled_data_all.csv"))
    bad_csv, bad_images = write_set(tmp_path / "bad", _corrupt(make_rows(8)))
    result = runner.invoke(app, ["import-paad", str(bad_csv), str(bad_images), "-o",
                                 str(tmp_path / "ds2")])
    assert isinstance(result.exception, DatasetError)
    assert "line 3:" in str(result.exception)


@given(st.lists(st.floats(width=32, allow_nan=False), min_size=0, max_size=40))
def test_float_lists_read_back_as_the_same_float32(values):
    text = format_floats(np.asarray(values, dtype=np.float32))
    np.testing.assert_array_equal(parse_floats(text, "c").astype(np.float32),
                                  np.asarray(values, dtype=np.float32))
    if values:
        assert numbers(text).size == len(values)
    else:
        assert text == "[]"


@given(st.integers(0, 12), st.integers(1000, 1100), st.integers(8, 11))
def test_parse_row_accepts_only_the_dataset_shapes(n_points, n_beams, horizon):
    fields = {
        "image_name": "a.png",
        "pred_traj_x": format_floats(0.2 * np.arange(1, n_points + 1)),
        "pred_traj_y": format_floats(np.zeros(n_points)),
        "lidar_scan": format_floats(np.ones(n_beams)),
        "label": "[" + ", ".join(["0"] * horizon) + "]",
    }
    ok = 1 <= n_points <= 9 and n_beams == 1081 and horizon == 10
    if ok:
        row = parse_row(fields)
        assert row.path_xy.shape == (9, 2) and np.isnan(row.path_xy[n_points:]).all()
    else:
        with pytest.raises(RowError):
            parse_row(fields)
