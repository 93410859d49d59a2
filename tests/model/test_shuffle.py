"""The uniform shuffle: every training row once per epoch, in an order whose statistics
are those of a uniform permutation, the same through threads or processes; the chunk
mode stays for datasets larger than the cache."""

from __future__ import annotations

import numpy as np
import pytest

from paad_data import names
from paad_data.model.loader import make_loader
from paad_data.model.stream import KEY_INDEX, ChunkStream
from paad_data.store.splits import read_split

FIELDS = (names.ARR_PATH_IMAGE, names.ARR_LIDAR)


def _stream(tiny_dataset, order: str = "uniform", **kwargs) -> ChunkStream:
    rows = read_split(tiny_dataset.root, tiny_dataset.splits / "train.parquet")
    return ChunkStream(tiny_dataset.root, rows, FIELDS, batch_size=8, shuffle=True, seed=3,
                       order=order, **kwargs)


def _orders(loader, epochs: int) -> list[list[np.ndarray]]:
    return [[b[KEY_INDEX].numpy() for b in loader] for _ in range(epochs)]


def _near_pairs(batches: list[np.ndarray], within: int) -> float:
    """The share of row pairs in the same batch whose split positions (rows of one
    shard lie together) are under ``within`` apart."""
    near = total = 0
    for batch in batches:
        gaps = np.abs(batch[:, None] - batch[None, :])[np.triu_indices(len(batch), 1)]
        near += int((gaps < within).sum())
        total += len(gaps)
    return near / total


def test_every_row_once_per_epoch_and_a_new_order_each_epoch(tiny_dataset) -> None:
    stream = _stream(tiny_dataset)
    epochs = _orders(make_loader(stream, workers=2, kind="threads"), 3)
    n = len(stream.rows)
    for batches in epochs:
        order = np.concatenate(batches)
        assert sorted(order.tolist()) == list(range(n))
        assert all(len(b) == 8 for b in batches[:-1])
    flat = [np.concatenate(b) for b in epochs]
    assert not np.array_equal(flat[0], flat[1]) and not np.array_equal(flat[1], flat[2])
    again = _orders(make_loader(_stream(tiny_dataset), workers=2, kind="threads"), 1)
    assert np.array_equal(np.concatenate(again[0]), flat[0])  # seeded


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_the_epoch_order_is_the_same_for_any_number_of_workers(tiny_dataset, workers) -> None:
    one = np.concatenate(_orders(make_loader(_stream(tiny_dataset), workers=0), 1)[0])
    threads = _orders(make_loader(_stream(tiny_dataset), workers=workers, kind="threads"), 1)
    processes = _orders(make_loader(_stream(tiny_dataset), workers=workers,
                                    kind="processes"), 1)
    assert np.array_equal(np.concatenate(threads[0]), one)
    assert np.array_equal(np.concatenate(processes[0]), one)


def test_order_statistics_are_those_of_a_uniform_permutation(tiny_dataset) -> None:
    stream = _stream(tiny_dataset)
    n = len(stream.rows)
    epochs = _orders(make_loader(stream, workers=2, kind="threads"), 20)
    # Rows under 32 apart share a batch as often as in a uniform permutation:
    # P(|i - j| < 32) = (2 * 32 - 1) / n - 32 * 31 / n^2 for two distinct random rows.
    expected = (2 * 32 - 1) / n - 32 * 31 / n**2
    share = _near_pairs([b for e in epochs for b in e], 32)
    assert abs(share - expected) < 0.25 * expected
    # Where a row lands in the epoch does not depend on where it is in the split.
    ranks = np.zeros((len(epochs), n))
    for k, batches in enumerate(epochs):
        ranks[k, np.concatenate(batches)] = np.arange(n)
    corr = [np.corrcoef(np.arange(n), r)[0, 1] for r in ranks]
    assert abs(float(np.mean(corr))) < 0.05
    # ... and each row's mean place is near the middle (chi-square-like spread).
    mean_place = ranks.mean(axis=0) / (n - 1)
    assert abs(float(mean_place.std()) - np.sqrt(1 / 12 / len(epochs))) < 0.02


def test_the_chunk_mode_is_what_the_uniform_one_improves_on(tiny_dataset) -> None:
    chunk = _orders(make_loader(_stream(tiny_dataset, "chunks", buffer_samples=32),
                                workers=1, kind="threads"), 10)
    uniform = _orders(make_loader(_stream(tiny_dataset), workers=1, kind="threads"), 10)
    # On 272 rows, "near" must be closer than 32 to tell the modes apart.
    assert _near_pairs([b for e in chunk for b in e], 4) > \
        3 * _near_pairs([b for e in uniform for b in e], 4)


def test_a_small_cache_gives_the_same_batches(tiny_dataset) -> None:
    big = _stream(tiny_dataset)
    small = _stream(tiny_dataset, cache_mb=1)  # a chunk of path images is about 1.3 MB
    got = [{k: v.numpy() for k, v in b.items()}
           for b in make_loader(small, workers=2, kind="threads")]
    want = [{k: v.numpy() for k, v in b.items()}
            for b in make_loader(big, workers=2, kind="threads")]
    for a, b in zip(got, want, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(a[key], b[key]), key
    # Each chunk is read once while it fits (twice where two threads miss it at once).
    assert len(big.units) <= big.cache.reads <= len(big.units) + 2
    assert small.cache.reads > big.cache.reads + 10
