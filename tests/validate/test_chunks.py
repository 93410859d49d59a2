"""A shard's chunk files missing or damaged: `validate` lists each by shard, array, chunk
and rows (with and without --checksums it fails), and every reader of shard arrays raises
a ChunkError naming them, where zarr alone would give fill values or a codec's error."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from split_synthetic import SynthDataset

import paad_data
from paad_data import names
from paad_data.errors import ChunkError
from paad_data.splitting import SplitRequest, split_dataset
from paad_data.store.layout import shard_path
from paad_data.store.validate import array_checksums, validate_dataset

TEST_DAY = "2021-06-03"  # the test split's day: its rows are in test.parquet once each


def _test_shard(ds: SynthDataset) -> str:
    return next(s for s in ds.shards if ds.day_of_shard[s] == TEST_DAY)


def _chunk(ds: SynthDataset, shard: str, array: str, index: int) -> Path:
    folder = shard_path(ds.root, shard) / array / "c" / str(index)
    while folder.is_dir():
        folder = folder / "0"
    return folder


def _position(ds: SynthDataset, shard: str, row: int) -> int:
    shards, rows = ds.index[names.COL_SHARD].to_pylist(), ds.index[names.COL_ROW].to_pylist()
    return next(i for i, (s, r) in enumerate(zip(shards, rows, strict=True))
                if s == shard and r == row)


def test_validate_lists_every_missing_and_undecodable_chunk(
    small_dataset: SynthDataset, cli: Any
) -> None:
    a, b, c = small_dataset.shards[:3]  # 12 samples each, chunks of 5: rows 0-4, 5-9, 10-11
    _chunk(small_dataset, a, names.ARR_LABEL, 1).unlink()
    lidar = _chunk(small_dataset, a, names.ARR_LIDAR, 2)
    lidar.write_bytes(lidar.read_bytes()[:100])
    _chunk(small_dataset, b, names.ARR_IMAGE, 0).unlink()
    _chunk(small_dataset, b, names.ARR_IMAGE, 2).unlink()
    xy = _chunk(small_dataset, c, names.ARR_PATH_XY, 0)
    xy.write_bytes(xy.read_bytes()[:-1])  # Blosc reads it, wrong, without a word
    report = validate_dataset(small_dataset.root)
    text = "\n".join(report.problems)
    pa, pb, pc = (shard_path(small_dataset.root, s) for s in (a, b, c))
    assert (f"{pa}/label: no chunk file for chunk(s) 1 (rows 5-9) (zarr would read those "
            "rows as the fill value)") in text
    assert f"{pa}/lidar: chunk(s) 2 (rows 10-11) do not decode (c/2/0: 100 bytes of a " in text
    assert f"{pb}/image: no chunk file for chunk(s) 0 (rows 0-4), 2 (rows 10-11)" in text
    assert f"{pc}/path_xy: chunk(s) 0 (rows 0-4) do not decode (c/0/0/0: " in text
    assert not report.ok and len(report.problems) >= 4

    got = cli("validate", small_dataset.root)
    assert got.code == 10 and "ok:" not in got.out
    assert f"problem: {pa}/label: no chunk file for chunk(s) 1 (rows 5-9)" in got.err
    got = cli("validate", small_dataset.root, "--checksums")  # every problem, no checksums
    assert got.code == 10 and "internal error" not in got.err
    assert f"problem: {pa}/label: no chunk file for chunk(s) 1 (rows 5-9)" in got.err
    assert f"problem: {pb}/image: no chunk file for chunk(s) 0 (rows 0-4)" in got.err
    assert "  " + a not in got.out  # no checksum lines


def test_a_clean_dataset_reads_every_chunk_and_passes(small_dataset: SynthDataset,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    from paad_data.store.chunks import ChunkFiles

    reads: list[tuple[str, int]] = []
    real = ChunkFiles.read
    monkeypatch.setattr(ChunkFiles, "read",
                        lambda self, i: reads.append((str(self.folder), i)) or real(self, i))
    report = validate_dataset(small_dataset.root)
    assert report.ok and report.warnings == []
    # Every chunk of every array, once: 6 arrays of 3 chunks per shard.
    assert len(reads) == len(set(reads)) == 6 * 3 * len(small_dataset.shards)


def _readers(ds: SynthDataset, shard: str, row: int, tmp: Path
             ) -> dict[str, Callable[[], object]]:
    """Every way paad-data reads a shard's arrays, each reading sample ``row`` of ``shard``."""
    from paad_data.interop.exporter import export_paad
    from paad_data.store.index import shard_rows
    from paad_data.store.splits import read_split
    from paad_data.viz.card import read_shards
    from paad_data.viz.preview import preview_dataset

    test = ds.root / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME / "test.parquet"
    return {
        "Dataset[i]": lambda: paad_data.open_dataset(ds.root)[_position(ds, shard, row)],
        "Dataset.arrays": lambda: paad_data.open_dataset(ds.root).arrays(shard, row),
        "split labels (train, evaluate)": lambda: read_split(ds.root, test),
        "preview": lambda: preview_dataset(ds.root, tmp / "p.png", split_file=test, n=100),
        "export-paad": lambda: export_paad(ds.root, tmp / "export", split_file=test),
        "card": lambda: read_shards(ds.root),
        "index": lambda: shard_rows(ds.root, shard),
        "checksums": lambda: array_checksums(ds.root),
    }


LABEL_READERS = ("Dataset[i]", "Dataset.arrays", "split labels (train, evaluate)", "preview",
                 "export-paad", "card", "index", "checksums")
LIDAR_READERS = ("Dataset[i]", "Dataset.arrays", "preview", "export-paad", "checksums")


@pytest.mark.parametrize("reader", LABEL_READERS)
def test_every_reader_names_a_missing_label_chunk(small_dataset: SynthDataset, tmp_path: Path,
                                                  reader: str) -> None:
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    shard = _test_shard(small_dataset)
    _chunk(small_dataset, shard, names.ARR_LABEL, 1).unlink()
    read = _readers(small_dataset, shard, 7, tmp_path)[reader]
    with pytest.raises(ChunkError, match=rf"{shard}.zarr: array label: chunk 1 \(rows 5-9\): "
                       "no chunk file label/c/1/0") as caught:
        read()
    assert caught.value.missing and caught.value.rows == (5, 10)


@pytest.mark.parametrize("reader", LIDAR_READERS)
def test_every_reader_names_an_undecodable_lidar_chunk(small_dataset: SynthDataset,
                                                       tmp_path: Path, reader: str) -> None:
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    shard = _test_shard(small_dataset)
    lidar = _chunk(small_dataset, shard, names.ARR_LIDAR, 2)
    lidar.write_bytes(lidar.read_bytes()[:100])
    read = _readers(small_dataset, shard, 11, tmp_path)[reader]
    with pytest.raises(ChunkError, match=rf"{shard}.zarr: array lidar: chunk 2 \(rows 10-11\): "
                       r"lidar/c/2/0 does not decode \(100 bytes of a \d+-byte Blosc frame\)"):
        read()


def test_the_rows_beside_a_damaged_chunk_still_read(small_dataset: SynthDataset) -> None:
    shard = _test_shard(small_dataset)
    _chunk(small_dataset, shard, names.ARR_LABEL, 1).unlink()
    ds = paad_data.open_dataset(small_dataset.root)
    for row in (4, 10):
        want = ds.index.slice(_position(small_dataset, shard, row), 1).to_pylist()[0]
        got = ds.arrays(shard, row)[names.ARR_LABEL]
        assert bool(got.any()) == want[names.COL_ANOMALOUS]


def test_the_training_loader_names_a_damaged_chunk(small_dataset: SynthDataset) -> None:
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    shard = _test_shard(small_dataset)
    lidar = _chunk(small_dataset, shard, names.ARR_LIDAR, 1)
    lidar.write_bytes(lidar.read_bytes()[:-3])
    test = paad_data.open_dataset(small_dataset.root).split().test
    stream = test.torch_dataset(fields=(names.ARR_LIDAR, names.ARR_PATH_IMAGE), batch_size=4,
                                shuffle=False)
    with pytest.raises(ChunkError, match=rf"{shard}.zarr: array lidar: chunk 1 \(rows 5-9\): "
                       "lidar/c/1/0 does not decode"):
        for _ in stream:
            pass


@pytest.mark.parametrize("command", ["preview", "export-paad"])
def test_commands_give_one_error_line(small_dataset: SynthDataset, tmp_path: Path, cli: Any,
                                      command: str) -> None:
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    shard = _test_shard(small_dataset)
    lidar = _chunk(small_dataset, shard, names.ARR_LIDAR, 0)
    lidar.write_bytes(b"\0" * 100)
    test = small_dataset.root / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME / "test.parquet"
    args = {"preview": ("--split", test, "--n", "100", "-o", tmp_path / "p.png"),
            "export-paad": ("--split", test, "-o", tmp_path / "export")}[command]
    got = cli(command, small_dataset.root, *args)
    assert got.code == 10, got.err
    assert f"{shard}.zarr: array lidar: chunk 0 (rows 0-4): lidar/c/0/0 does not decode" in \
        got.error_line()


def test_a_worker_process_of_the_loader_names_a_damaged_chunk_in_one_line(
        small_dataset: SynthDataset) -> None:
    """In a DataLoader worker process (the loader on a GPU) the error comes back as the
    worker raised it, not as torch's re-raise holding the worker's traceback."""
    split_dataset(small_dataset.root, SplitRequest(test_count=1))
    shard = _test_shard(small_dataset)
    lidar = _chunk(small_dataset, shard, names.ARR_LIDAR, 1)
    lidar.write_bytes(lidar.read_bytes()[:-3])
    test = paad_data.open_dataset(small_dataset.root).split().test
    loader = test.loader(batch_size=4, workers=1, kind="processes", order="chunks")
    with pytest.raises(ChunkError) as err:
        for _ in loader:
            pass
    text = str(err.value)
    assert text.startswith(f"{small_dataset.root / names.SHARDS_DIR / shard}.zarr: array "
                           "lidar: chunk 1 (rows 5-9)"), text
    assert "\n" not in text and "Traceback" not in text
