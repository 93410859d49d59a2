"""The public Python API against plain zarr/pyarrow reads, and its loader against the one
``paad-data train`` trains on."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
import zarr

import paad_data
from paad_data import names
from paad_data.errors import DatasetError, SplitError
from paad_data.render import render_path_image
from paad_data.store.layout import shard_path


def test_import_is_light_and_every_public_name_resolves() -> None:
    code = ("import sys, paad_data; "
            "paad_data.open_dataset, paad_data.Dataset, paad_data.extract, paad_data.split; "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
    for name in paad_data.__all__:
        assert getattr(paad_data, name) is not None, name
        if callable(getattr(paad_data, name)) and not name.startswith("_"):
            assert getattr(paad_data, name).__doc__, f"{name} has no docstring"
    with pytest.raises(AttributeError):
        _ = paad_data.no_such_name  # type: ignore[attr-defined]


def test_open_dataset_gives_the_index_and_the_arrays_as_stored(tiny_dataset) -> None:
    ds = paad_data.open_dataset(str(tiny_dataset.root))
    index = pq.read_table(tiny_dataset.root / names.INDEX_FILE)
    assert ds.index.equals(index) and len(ds) == index.num_rows
    assert ds.days == sorted(set(index.column(names.COL_DAY).to_pylist()))
    assert ds.recordings == list(dict.fromkeys(index.column(names.COL_RECORDING).to_pylist()))
    assert ds.splits == ["default"]
    rows = index.to_pylist()
    for i in (0, 1, len(ds) // 2, len(ds) - 1, -1):
        sample = ds[i]
        expected_row = rows[i]
        assert sample[names.COL_SHARD] == expected_row[names.COL_SHARD]
        assert sample[names.COL_ANOMALOUS] == expected_row[names.COL_ANOMALOUS]
        group = zarr.open_group(str(shard_path(tiny_dataset.root, expected_row["shard"])),
                                mode="r")
        for name in names.SHARD_ARRAYS:
            stored = np.asarray(group[name][expected_row[names.COL_ROW]])
            np.testing.assert_array_equal(sample[name], stored, err_msg=f"{i} {name}")
    with pytest.raises(IndexError):
        ds[len(ds)]
    with pytest.raises(SplitError, match="no such split"):
        ds.split("nope")
    with pytest.raises(DatasetError, match="no dataset folder"):
        paad_data.open_dataset(tiny_dataset.root / "missing")


def test_split_rows_flips_and_weights_are_the_split_files(tiny_dataset) -> None:
    ds = paad_data.open_dataset(tiny_dataset.root)
    split = ds.split("default")
    assert split.val is None
    for sub, part in ((split.train, "train"), (split.test, "test")):
        table = pq.read_table(tiny_dataset.splits / f"{part}.parquet")
        assert sub.table.equals(table) and len(sub) == table.num_rows
        np.testing.assert_array_equal(sub.shard, table.column("shard").to_pylist())
        np.testing.assert_array_equal(sub.row, table.column("row").to_numpy())
        np.testing.assert_array_equal(sub.flip, table.column("flip").to_numpy())
        np.testing.assert_array_equal(sub.weight, table.column("weight").to_numpy())
        index = ds.index.to_pylist()
        where = {(r["shard"], r["row"]): k for k, r in enumerate(index)}
        for j in range(len(sub)):
            expected = ds[where[(sub.shard[j], int(sub.row[j]))]][names.ARR_LABEL]
            np.testing.assert_array_equal(sub.label[j], expected)
    flipped = np.flatnonzero(split.train.flip)
    assert len(flipped) > 0  # the balanced training set holds mirrored anomalies
    j = int(flipped[0])
    row = split.train[j]
    plain = ds.arrays(row["shard"], row["row"])
    np.testing.assert_array_equal(row["image"], plain["image"][:, ::-1])
    np.testing.assert_array_equal(row["lidar"], plain["lidar"][::-1])
    np.testing.assert_array_equal(row["path_xy"][:, 1], -plain["path_xy"][:, 1])
    np.testing.assert_array_equal(row["path_image"], render_path_image(row["path_xy"]))
    assert row["flip"] is True
    unflipped = int(np.flatnonzero(~split.train.flip)[0])
    same = split.train[unflipped]
    np.testing.assert_array_equal(
        same["image"], ds.arrays(same["shard"], same["row"])["image"])


def _record_train_batches(monkeypatch):
    """What ``paad-data train``'s loop receives, batch by batch (its Feed's output)."""
    from paad_data.model import feed as feed_module

    seen: list[dict[str, torch.Tensor]] = []
    original = feed_module.Feed.epoch

    def spy(self, epoch):
        for inputs, batch in original(self, epoch):
            seen.append({k: v.clone() for k, v in
                         feed_module.model_batch(inputs, batch, self.device).items()})
            yield inputs, batch

    monkeypatch.setattr(feed_module.Feed, "epoch", spy)
    return seen


@pytest.mark.parametrize("workers", [0, 1])
def test_api_loader_gives_train_s_batches(cli, tiny_dataset, tmp_path, monkeypatch,
                                          workers) -> None:
    seen = _record_train_batches(monkeypatch)
    run = tmp_path / "run"
    out = cli("train", "--dataset", tiny_dataset.root, "--arch", "tiny", "--epochs", "1",
              "--device", "cpu", "--workers", workers, "--seed", 7, "-o", run)
    assert out.code == 0, out.err
    assert seen, "train fed no batch"
    config = json.loads((run / "config.json").read_text())
    monkeypatch.undo()
    loader = paad_data.open_dataset(tiny_dataset.root).split().train.loader(
        batch_size=config["batch_size"], workers=workers, device="cpu", seed=7)
    mine = list(loader)
    assert len(mine) == len(seen)
    for k, (a, b) in enumerate(zip(mine, seen, strict=True)):
        assert set(a) == set(b)
        for key in a:
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0,
                                       msg=lambda m, k=k, key=key: f"batch {k} {key}: {m}")
    # A different seed gives another order: the comparison above could fail.
    other = next(iter(paad_data.open_dataset(tiny_dataset.root).split().train.loader(
        batch_size=config["batch_size"], workers=workers, device="cpu", seed=8)))
    assert not torch.equal(other["index"], mine[0]["index"])


def test_bad_api_arguments_are_usage_errors_naming_the_value(tiny_dataset, tmp_path) -> None:
    from paad_data.errors import UsageError

    split = paad_data.open_dataset(tiny_dataset.root).split("default")
    for kwargs, named in (({"batch_size": 0}, "batch_size=0"), ({"cache_mb": -1}, "cache_mb=-1"),
                          ({"workers": -2}, "workers=-2"), ({"batch_size": 2.5}, "batch_size=2.5")):
        with pytest.raises(UsageError, match=named):
            split.train.loader(**kwargs)
    with pytest.raises(UsageError, match="batch_size=0"):
        split.train.torch_dataset(batch_size=0)
    # the figure format is checked before anything is scored or written
    with pytest.raises(UsageError, match="'jpg' is not one of png, pdf, svg"):
        paad_data.evaluate(tmp_path / "no.pt", tiny_dataset.splits / "test.parquet",
                           output=tmp_path / "ev", figure_format="jpg")
    assert not (tmp_path / "ev").exists()
    with pytest.raises(UsageError, match="'eps'"):
        paad_data.train(output=tmp_path / "run", figure_format="eps")


def test_open_dataset_on_a_folder_that_is_not_a_dataset(tmp_path) -> None:
    (tmp_path / "recordings").mkdir()
    with pytest.raises(DatasetError, match="not a dataset"):
        paad_data.open_dataset(tmp_path / "recordings")
    (tmp_path / "half" / names.SHARDS_DIR).mkdir(parents=True)  # an extraction cut short
    with pytest.raises(DatasetError, match="the extraction did not finish"):
        paad_data.open_dataset(tmp_path / "half")
