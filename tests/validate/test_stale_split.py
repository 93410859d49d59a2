"""A split made before more recordings were extracted: `validate` warns that it does not
cover them (the dataset stays valid) and `train` logs one warning naming them."""

from __future__ import annotations

import json
import logging
from typing import Any

import pytest
from split_synthetic import SynthDataset

from paad_data import names
from paad_data.splitting import SplitRequest, split_dataset
from paad_data.store.index import write_index
from paad_data.store.install import write_shard
from paad_data.store.layout import read_shard_array, shard_attrs, split_dir
from paad_data.store.splits import stale_split, warn_if_stale
from paad_data.store.validate import validate_dataset


def _extract_another(ds: SynthDataset, like: str, shard: str, recording: str) -> None:
    """A new shard (a copy of ``like`` under another recording name), then the index
    rebuilt, as `paad-data extract` of one more recording does."""
    arrays = {name: read_shard_array(ds.root, like, name) for name in names.SHARD_ARRAYS}
    attrs = shard_attrs(ds.root, like)
    attrs[names.ATTR_RECORDING] = {**attrs[names.ATTR_RECORDING], "name": recording}
    write_shard(ds.root, shard, arrays, attrs, chunk_samples=5)
    write_index(ds.root)


def test_validate_warns_of_a_split_older_than_the_index(small_dataset: SynthDataset,
                                                        cli: Any) -> None:
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    split_dataset(small_dataset.root, SplitRequest(folds=True, name="loo"))
    assert validate_dataset(small_dataset.root).warnings == []
    rows = small_dataset.index.num_rows
    _extract_another(small_dataset, small_dataset.shards[0], "new-a", "rec-new-a.bag")
    _extract_another(small_dataset, small_dataset.shards[1], "new-b", "rec-new-b.bag")
    report = validate_dataset(small_dataset.root)
    assert report.ok, report.problems  # consistent, only older: a warning, not a problem
    folder = split_dir(small_dataset.root)
    want = (f"{folder}: split default was made from {rows} index rows, the index now has "
            f"{rows + 24}: it does not cover 2 recording(s) extracted since: rec-new-a.bag, "
            "rec-new-b.bag; rerun `paad-data split` to train and test on them")
    assert want in report.warnings
    folds = [w for w in report.warnings if "split loo/fold-" in w]
    assert len(folds) == 3 and all("rec-new-a.bag, rec-new-b.bag" in w for w in folds)
    got = cli("validate", small_dataset.root)
    assert got.code == 0 and f"warning: {want}" in " ".join(got.err.split())

    split_dataset(small_dataset.root, SplitRequest(test_count=1))  # made again: covers them
    assert stale_split(folder, small_dataset.index) is not None  # against the old index
    assert not any("split default " in w for w in validate_dataset(small_dataset.root).warnings)


def test_train_logs_one_warning_naming_the_recordings(small_dataset: SynthDataset,
                                                      caplog: pytest.LogCaptureFixture) -> None:
    import paad_data
    from paad_data.model.train import _read_rows

    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    config = paad_data.train_config(small_dataset.root, arch="tiny", device="cpu")
    caplog.clear()  # the split's own warnings
    with caplog.at_level(logging.WARNING):
        _read_rows(config)
    assert caplog.records == []
    _extract_another(small_dataset, small_dataset.shards[0], "new-a", "rec-new-a.bag")
    with caplog.at_level(logging.WARNING):
        train_rows, _, _ = _read_rows(config)
    (record,) = caplog.records
    assert record.levelno == logging.WARNING
    assert "does not cover 1 recording(s) extracted since: rec-new-a.bag; rerun " \
        "`paad-data split`" in record.getMessage()
    assert "new-a" not in train_rows.shards  # what the warning is about


def test_a_split_made_from_this_index_is_not_stale(small_dataset: SynthDataset) -> None:
    """A recording with no row in the split (all its rows balanced away, say) is not left
    out when the split was made from the same index."""
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    folder = split_dir(small_dataset.root)
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    train = pq.read_table(folder / "train.parquet")
    dropped = small_dataset.shards[0]
    pq.write_table(train.filter(pc.not_equal(train[names.COL_SHARD], dropped)),
                   folder / "train.parquet")
    assert stale_split(folder, small_dataset.index) is None
    assert warn_if_stale(small_dataset.root, folder) is None


def test_the_published_partition_and_splits_without_summary_are_left_alone(
    small_dataset: SynthDataset,
) -> None:
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    folder = split_dir(small_dataset.root)
    _extract_another(small_dataset, small_dataset.shards[0], "new-a", "rec-new-a.bag")
    import pyarrow.parquet as pq

    index = pq.read_table(small_dataset.root / names.INDEX_FILE)
    assert stale_split(folder, index) is not None
    summary_file = folder / names.SPLIT_SUMMARY_FILE
    summary = json.loads(summary_file.read_text())
    summary_file.write_text(json.dumps({**summary, "source": "published PAAD partition"}))
    assert stale_split(folder, index) is None  # import-paad's: imported shards only
    summary_file.unlink()
    assert stale_split(folder, index) is None  # nothing to tell by
