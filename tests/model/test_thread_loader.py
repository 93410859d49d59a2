"""The thread loader: the DataLoader's batches in the DataLoader's order, from threads;
errors raised in the consumer, threads stopped when the loop ends early."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import torch

from paad_data import names
from paad_data.errors import DatasetError
from paad_data.model.augment import Jitter
from paad_data.model.loader import ThreadLoader, make_loader
from paad_data.model.stream import KEY_INDEX, ChunkStream
from paad_data.store.splits import read_split

ALL = (names.ARR_IMAGE, names.ARR_PATH_IMAGE, names.ARR_LIDAR)


def _stream(tiny_dataset, *, normalise: bool, jitter: bool = False) -> ChunkStream:
    rows = read_split(tiny_dataset.root, tiny_dataset.splits / "train.parquet")
    return ChunkStream(tiny_dataset.root, rows, ALL, batch_size=8, shuffle=True, seed=5,
                       buffer_samples=32, normalise=normalise,
                       jitter=Jitter() if jitter else None)


def _epochs(loader, n: int) -> list[list[dict[str, np.ndarray]]]:
    return [[{k: v.numpy() for k, v in b.items()} for b in loader] for _ in range(n)]


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_threads_give_the_dataloader_batches_in_its_order(tiny_dataset, workers: int) -> None:
    threads = _epochs(make_loader(_stream(tiny_dataset, normalise=False), workers=workers,
                                  kind="threads"), 2)
    processes = _epochs(make_loader(_stream(tiny_dataset, normalise=False), workers=workers,
                                    kind="processes"), 2)
    assert len(threads[0]) > workers  # several batches per worker
    for got, want in zip(threads, processes, strict=True):
        assert len(got) == len(want)
        for a, b in zip(got, want, strict=True):
            assert a.keys() == b.keys()
            for k in a:
                np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(np.concatenate([b[KEY_INDEX] for b in threads[0]]),
                              np.concatenate([b[KEY_INDEX] for b in threads[1]]))


@pytest.mark.parametrize("jitter", [True, False])
def test_threads_normalise_as_the_worker_processes_do(tiny_dataset, jitter: bool) -> None:
    got = _epochs(make_loader(_stream(tiny_dataset, normalise=True, jitter=jitter), workers=2,
                              kind="threads"), 1)[0]
    want = _epochs(make_loader(_stream(tiny_dataset, normalise=True, jitter=jitter),
                               workers=2, kind="processes"), 1)[0]
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert a[names.ARR_IMAGE].dtype == np.float32
        np.testing.assert_array_equal(a[KEY_INDEX], b[KEY_INDEX])
        for k in ALL:
            np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-5)


@pytest.mark.parametrize("frames", ["raw", "source"])
@pytest.mark.parametrize("order", ["uniform", "chunks"])
def test_frames_normalised_as_gathered_equal_the_batch_normalisation(
    request, monkeypatch, frames: str, order: str
) -> None:
    """Without jitter, a loader thread normalises each frame as it decodes or copies it
    (``_normalised_images``); the batches are those of normalising the gathered uint8
    batch afterwards (``_images``, then ``normalise_batch``), bit for bit, mirrored rows
    included."""
    data = request.getfixturevalue("tiny_source_dataset" if frames == "source"
                                   else "tiny_dataset")
    rows = read_split(data.root, data.splits / "train.parquet")
    assert rows.flip.any()

    def batches() -> list[dict[str, torch.Tensor]]:
        stream = ChunkStream(data.root, rows, ALL, batch_size=8, shuffle=True, seed=5,
                             buffer_samples=32, normalise=True, order=order)
        return list(stream.batches(1, 0, 1))

    calls = []
    fused_images = ChunkStream._normalised_images

    def spy(self, *args):  # type: ignore[no-untyped-def]
        calls.append(1)
        return fused_images(self, *args)

    monkeypatch.setattr(ChunkStream, "_normalised_images", spy)
    got = batches()
    assert len(calls) == len(got) > 1  # every batch took the fused path
    monkeypatch.setattr(ChunkStream, "_fused", lambda self: False)
    want = batches()
    assert len(calls) == len(got)
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
            assert torch.equal(a[k], b[k]), k
        assert a[names.ARR_IMAGE].dtype == torch.float32
        assert a[names.ARR_IMAGE].is_contiguous()


def test_threads_decode_source_frames_as_the_worker_processes_do(tiny_source_dataset
                                                                 ) -> None:
    """Several threads decoding JPEGs at once (simplejpeg, cv2) give the worker processes'
    batches, uint8 frames and normalised ones (within the processes' torch rounding)."""
    for normalise in (False, True):
        got = _epochs(make_loader(_stream(tiny_source_dataset, normalise=normalise),
                                  workers=3, kind="threads"), 1)[0]
        want = _epochs(make_loader(_stream(tiny_source_dataset, normalise=normalise),
                                   workers=3, kind="processes"), 1)[0]
        assert len(got) == len(want) > 3
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a[KEY_INDEX], b[KEY_INDEX])
            for k in ALL:
                if normalise:
                    np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-5)
                else:
                    np.testing.assert_array_equal(a[k], b[k])


def test_a_jittered_or_forked_stream_does_not_normalise_frames_as_gathered(tiny_dataset
                                                                           ) -> None:
    assert _stream(tiny_dataset, normalise=True)._fused()
    assert not _stream(tiny_dataset, normalise=True, jitter=True)._fused()
    assert not _stream(tiny_dataset, normalise=False)._fused()


def _loader_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("loader-")]


def test_leaving_early_stops_the_threads(tiny_dataset) -> None:
    loader = ThreadLoader(_stream(tiny_dataset, normalise=False), workers=2, prefetch=1)
    for _ in loader:
        assert len(_loader_threads()) == 2
        break
    assert _loader_threads() == []
    assert sum(1 for _ in loader) > 1  # the next epoch runs whole


def test_a_thread_error_is_raised_in_the_consumer(tiny_dataset, monkeypatch) -> None:
    stream = _stream(tiny_dataset, normalise=False)
    original = ChunkStream._read_chunk
    calls = []

    def failing(self, unit):
        calls.append(unit)
        if len(calls) == 3:
            raise DatasetError("chunk unreadable (test)")
        return original(self, unit)

    monkeypatch.setattr(ChunkStream, "_read_chunk", failing)
    with pytest.raises(DatasetError, match="chunk unreadable"):
        for _ in ThreadLoader(stream, workers=2):
            pass
    assert _loader_threads() == []


def test_batches_are_torch_tensors(tiny_dataset) -> None:
    batch = next(iter(ThreadLoader(_stream(tiny_dataset, normalise=True), workers=2)))
    assert isinstance(batch[names.ARR_IMAGE], torch.Tensor)
    assert batch[names.ARR_IMAGE].shape[1] == 3


def test_an_unknown_loader_kind_is_a_usage_error(tiny_dataset) -> None:
    from paad_data.errors import UsageError

    with pytest.raises(UsageError, match="loader 'thread': use processes or threads"):
        make_loader(_stream(tiny_dataset, normalise=False), workers=2, kind="thread")
