"""The chunked loader: every split row once per epoch, flip rows mirrored, shuffled by seed."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import zarr

from paad_data import names
from paad_data.errors import SplitError
from paad_data.model.augment import IMAGENET_MEAN, IMAGENET_STD, prepare
from paad_data.model.chunks import fields_for, plan_chunks
from paad_data.model.loader import make_loader
from paad_data.model.stream import KEY_INDEX, ChunkStream
from paad_data.render.bev import render_bev_path_image
from paad_data.store.chunks import ChunkFiles
from paad_data.store.layout import shard_path
from paad_data.store.splits import read_split

ALL = (names.ARR_IMAGE, names.ARR_PATH_IMAGE, names.ARR_LIDAR)


def _collect(batches) -> dict[str, np.ndarray]:
    parts: dict[str, list[np.ndarray]] = {}
    for b in batches:
        for k, v in b.items():
            parts.setdefault(k, []).append(v.numpy())
    merged = {k: np.concatenate(v) for k, v in parts.items()}
    order = np.argsort(merged[KEY_INDEX])
    return {k: v[order] for k, v in merged.items()}


def _shard(ds, shard: str, field: str) -> np.ndarray:
    return np.asarray(zarr.open_group(str(shard_path(ds.root, shard)), mode="r")[field][:])


def test_flip_rows_are_mirrored_and_every_row_comes_once(tiny_dataset) -> None:
    rows = read_split(tiny_dataset.root, tiny_dataset.splits / "train.parquet")
    assert rows.flip.any() and not rows.flip.all()
    stream = ChunkStream(tiny_dataset.root, rows, ALL, batch_size=16, shuffle=True,
                         buffer_samples=64)
    got = _collect(stream)
    assert np.array_equal(got[KEY_INDEX], np.arange(len(rows)))
    for i in np.flatnonzero(rows.flip)[:5].tolist() + np.flatnonzero(~rows.flip)[:3].tolist():
        shard, row = rows.shards[rows.shard_id[i]], rows.row[i]
        image = _shard(tiny_dataset, shard, names.ARR_IMAGE)[row]
        path = _shard(tiny_dataset, shard, names.ARR_PATH_IMAGE)[row]
        lidar = _shard(tiny_dataset, shard, names.ARR_LIDAR)[row]
        if rows.flip[i]:
            image, path, lidar = image[:, ::-1], path[:, ::-1], lidar[::-1]
            assert not np.array_equal(got[names.ARR_IMAGE][i], image[:, ::-1])
        assert np.array_equal(got[names.ARR_IMAGE][i], image)
        assert np.array_equal(got[names.ARR_PATH_IMAGE][i], path)
        assert np.array_equal(got[names.ARR_LIDAR][i], lidar)
        assert np.array_equal(got[names.ARR_LABEL][i], _shard(tiny_dataset, shard,
                                                               names.ARR_LABEL)[row])


def test_bev_view_renders_the_mirrored_plan(tiny_dataset) -> None:
    rows = read_split(tiny_dataset.root, tiny_dataset.splits / "train.parquet")
    stream = ChunkStream(tiny_dataset.root, rows, fields_for(("lidar",), "bev"), batch_size=32,
                         shuffle=False)
    got = _collect(stream)
    i = int(np.flatnonzero(rows.flip)[0])
    xy = _shard(tiny_dataset, rows.shards[rows.shard_id[i]], names.ARR_PATH_XY)[rows.row[i]]
    xy = xy * np.array([1.0, -1.0], np.float32)
    assert np.array_equal(got[names.ARR_PATH_IMAGE][i], render_bev_path_image(xy))
    assert names.ARR_IMAGE not in got


def test_shuffle_is_seeded_per_epoch_and_workers_deliver_every_row(tiny_dataset) -> None:
    rows = read_split(tiny_dataset.root, tiny_dataset.splits / "train.parquet")

    def order(seed: int, epoch: int, workers: int = 0) -> np.ndarray:
        stream = ChunkStream(tiny_dataset.root, rows, (names.ARR_LIDAR, names.ARR_PATH_IMAGE),
                             batch_size=16, shuffle=True, seed=seed, start_epoch=epoch,
                             buffer_samples=64)
        loader = make_loader(stream, workers=workers)
        return np.concatenate([b[KEY_INDEX].numpy() for b in loader])

    first = order(0, 0)
    assert np.array_equal(first, order(0, 0))
    assert not np.array_equal(first, order(0, 1))
    assert not np.array_equal(first, order(1, 0))
    two = order(0, 0, workers=2)
    assert np.array_equal(np.sort(two), np.arange(len(rows)))
    assert np.array_equal(two, order(0, 0, workers=2))


def test_chunks_group_rows_by_shard_chunk(tiny_dataset) -> None:
    rows = read_split(tiny_dataset.root, tiny_dataset.splits / "train.parquet")
    units = plan_chunks(rows, dict.fromkeys(range(len(rows.shards)), 32))
    assert sum(len(u.positions) for u in units) == len(rows)
    for u in units:
        r = rows.row[u.positions]
        assert np.all((r >= u.start) & (r < u.stop))
        assert np.all(rows.shard_id[u.positions] == u.shard_id)


def test_normalisation_constants(tiny_dataset) -> None:
    batch = {
        names.ARR_IMAGE: torch.full((1, 240, 320, 3), 255, dtype=torch.uint8),
        names.ARR_PATH_IMAGE: torch.full((1, 128, 320), 255, dtype=torch.uint8),
        names.ARR_LIDAR: torch.tensor([[0.5, 3.0, float("nan"), -1.0] + [1.85] * 1077]),
    }
    inputs = prepare(batch, torch.device("cpu"))
    expected = [(1 - m) / s for m, s in zip(IMAGENET_MEAN, IMAGENET_STD, strict=True)]
    assert torch.allclose(inputs.image[0, :, 0, 0], torch.tensor(expected))
    assert inputs.path.shape == (1, 1, 128, 320) and float(inputs.path.max()) == 1.0
    assert torch.allclose(inputs.lidar[0, :4], torch.tensor([0.5 / 1.85, 1.0, 1.0, 0.0]))


def test_a_missing_split_file_names_the_command(tiny_dataset) -> None:
    with pytest.raises(SplitError, match="paad-data split"):
        read_split(tiny_dataset.root, tiny_dataset.splits / "val.parquet")


def test_chunk_files_and_zarr_deliver_the_same_batches(tiny_dataset, monkeypatch) -> None:
    rows = read_split(tiny_dataset.root, tiny_dataset.splits / "train.parquet")

    def batches() -> list[dict[str, np.ndarray]]:
        stream = ChunkStream(tiny_dataset.root, rows, ALL, batch_size=16, shuffle=True,
                             seed=3, buffer_samples=64)
        return [{k: v.numpy() for k, v in b.items()} for b in stream]

    direct = batches()
    monkeypatch.setattr(ChunkFiles, "open", classmethod(lambda cls, folder: None))
    through_zarr = batches()
    assert len(direct) == len(through_zarr) > 1
    for a, b in zip(direct, through_zarr, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
