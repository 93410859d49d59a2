"""A dataset as Python objects: ``open_dataset(path)`` gives a ``Dataset`` (its index, its
samples by position, its recordings, days and splits), ``Dataset.split(name)`` a ``Split``
whose ``train``, ``test`` and ``val`` are ``Subset`` s: the rows of a split file with
their flips and weights, readable one by one or as the training loader's batches.

Only numpy, pyarrow and zarr are imported here; torch is imported by ``Subset.loader``
and ``Subset.torch_dataset`` alone.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.errors import DatasetError, SplitError, UsageError
from paad_data.render.projection import mirror_sample_arrays
from paad_data.store import layout
from paad_data.store.frames import frame_at
from paad_data.store.splits import SplitRows, read_split, read_split_table

if TYPE_CHECKING:
    from paad_data.model.feed import EpochLoader
    from paad_data.model.stream import ChunkStream

__all__ = ["Dataset", "Split", "Subset", "open_dataset"]

Sample = dict[str, Any]
ARRAYS = (names.ARR_IMAGE, names.ARR_PATH_IMAGE, names.ARR_PATH_XY, names.ARR_LIDAR,
          names.ARR_LABEL, names.ARR_STAMP)
_SPLIT_PARTS = (names.SPLIT_TRAIN, names.SPLIT_TEST, names.SPLIT_VAL)


def open_dataset(path: str | Path, *, cache: str | Path | None = None) -> Dataset:
    """Open the dataset at ``path`` (a folder ``paad-data extract`` wrote), read-only.

    ``path`` may be a URL (``s3://bucket/dataset``, ``gs://...``, ``memory://...``): its
    committed shards are pulled into a local copy, kept in ``cache`` where given (only
    what changed is downloaded next time), else in a scratch folder that goes with the
    Dataset. Raises ``DatasetError`` (one line, naming the folder) where there is no
    complete dataset: no folder, or no index because an extraction did not finish.
    """
    from paad_data.storage.location import as_location, is_url

    where = as_location(path)
    if not is_url(where):
        return Dataset(Path(where))
    from paad_data.storage.session import Locations

    pulled = Locations()
    local = pulled.dataset(where, cache=None if cache is None else Path(cache))
    dataset = Dataset(local)
    dataset._keep = pulled  # the scratch copy lives as long as the Dataset
    return dataset


class Dataset:
    """A dataset's samples, in the order of its index (``index.parquet``).

    ``ds[i]`` is sample ``i`` of the index: a dict of numpy arrays (``image`` (240,320,3)
    uint8 RGB, decoded where the shard stores JPEG/PNG files; ``path_image`` (128,320)
    uint8; ``path_xy`` (9,2) float32 metres; ``lidar`` (1081,) float32 metres; ``label``
    (10,) uint8; ``stamp_ns`` int64) with the index row's columns beside them (``shard``,
    ``row``, ``recording``, ``day``, ``anomalous``, ...). Each access reads the shard; for
    epochs of batches use a split's ``loader``.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.index: Any = layout.read_index(path)  # a pyarrow Table
        self._shards: dict[str, Any] = {}
        self._cameras: dict[str, Any] = {}
        self._keep: Any = None  # what holds a pulled copy of a remote dataset

    def __repr__(self) -> str:
        return (f"Dataset({str(self.path)!r}: {len(self)} samples, "
                f"{len(self.recordings)} recordings, {len(self.days)} days)")

    def __len__(self) -> int:
        return int(self.index.num_rows)

    def __iter__(self) -> Iterator[Sample]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, i: int) -> Sample:
        row = self.index.slice(_position(i, len(self), "sample"), 1).to_pylist()[0]
        sample = self.arrays(row[names.COL_SHARD], int(row[names.COL_ROW]))
        return {**row, **sample}

    @property
    def meta(self) -> dict[str, Any]:
        """``dataset.json``: the format version and what wrote it."""
        return layout.read_dataset_meta(self.path)

    @property
    def recordings(self) -> list[str]:
        """The recordings the samples came from, in the order of the index."""
        return list(dict.fromkeys(self.index.column(names.COL_RECORDING).to_pylist()))

    @property
    def days(self) -> list[str]:
        """The recording days (ISO dates), sorted."""
        return sorted(set(self.index.column(names.COL_DAY).to_pylist()))

    @property
    def shards(self) -> list[str]:
        """The shard names, in the order of the index."""
        return list(dict.fromkeys(self.index.column(names.COL_SHARD).to_pylist()))

    @property
    def splits(self) -> list[str]:
        """The names of the splits under ``DATASET/splits`` (a fold is ``NAME/DAY``)."""
        root = self.path / names.SPLITS_DIR
        if not root.is_dir():
            return []
        found = [p.parent.relative_to(root).as_posix()
                 for p in root.rglob(f"{names.SPLIT_TRAIN}.parquet")]
        return sorted(n for n in found if not n.startswith(names.TMP_PREFIX))

    def split(self, name: str = names.DEFAULT_SPLIT_NAME) -> Split:
        """The split ``DATASET/splits/NAME`` (``paad-data split --name NAME`` wrote it)."""
        folder = self.path / names.SPLITS_DIR / name
        if not (folder / f"{names.SPLIT_TRAIN}.parquet").is_file():
            known = ", ".join(self.splits) or "none"
            raise SplitError(f"{folder}: no such split (splits here: {known}); run "
                             f"`paad-data split --by-day --name {name} {self.path}`")
        return Split(self, name, folder)

    def arrays(self, shard: str, row: int, *, flip: bool = False) -> Sample:
        """Sample ``row`` of ``shard`` as numpy arrays, mirrored when ``flip`` (image
        flipped, plan y negated and its path image drawn anew, LiDAR reversed)."""
        group = self._group(shard)
        n = int(group[names.ARR_STAMP].shape[0])
        if not 0 <= row < n:
            raise DatasetError(f"{layout.shard_path(self.path, shard)}: row {row} beyond its "
                               f"{n} samples")
        out: Sample = {name: np.asarray(group[name][row]) for name in ARRAYS
                       if name != names.ARR_IMAGE}
        out[names.ARR_IMAGE] = frame_at(group[names.ARR_IMAGE][row],
                                        layout.shard_path(self.path, shard), row)
        if flip:
            image, path_image, xy, lidar = mirror_sample_arrays(
                out[names.ARR_IMAGE], out[names.ARR_PATH_XY], out[names.ARR_LIDAR],
                self._camera(shard))
            out.update({names.ARR_IMAGE: image, names.ARR_PATH_IMAGE: path_image,
                        names.ARR_PATH_XY: xy, names.ARR_LIDAR: lidar})
        return out

    def _group(self, shard: str) -> Any:
        group = self._shards.get(shard)
        if group is None:
            group = self._shards[shard] = layout.open_shard(self.path, shard)
        return group

    def _camera(self, shard: str) -> Any:
        camera = self._cameras.get(shard)
        if camera is None:
            camera = self._cameras[shard] = layout.shard_camera(self._group(shard))
        return camera


class Split:
    """A split of a dataset: ``train``, ``test`` and ``val`` (None where the split has no
    validation days), each a ``Subset``; ``summary`` is its ``summary.json``."""

    def __init__(self, dataset: Dataset, name: str, folder: Path) -> None:
        self.dataset = dataset
        self.name = name
        self.folder = folder
        parts = {part: Subset(dataset, part, folder / f"{part}.parquet")
                 for part in _SPLIT_PARTS if (folder / f"{part}.parquet").is_file()}
        if names.SPLIT_TEST not in parts:
            raise SplitError(f"{folder}: no {names.SPLIT_TEST}.parquet; rerun `paad-data "
                             "split`")
        self.train: Subset = parts[names.SPLIT_TRAIN]
        self.test: Subset = parts[names.SPLIT_TEST]
        self.val: Subset | None = parts.get(names.SPLIT_VAL)

    def __repr__(self) -> str:
        sizes = ", ".join(f"{s.name} {len(s)}" for s in (self.train, self.test, self.val)
                          if s is not None)
        return f"Split({self.name!r}: {sizes})"

    @property
    def summary(self) -> dict[str, Any]:
        import json

        path = self.folder / names.SPLIT_SUMMARY_FILE
        if not path.is_file():
            return {}
        data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        return data


class Subset:
    """The rows of one split file: which sample (``shard``, ``row``), whether it is the
    mirrored copy (``flip``), its ``weight`` and ``day``, and its ``label`` (N,10).

    ``subset[j]`` is row ``j`` as a sample (mirrored where ``flip``) with the split file's
    columns beside the arrays. ``loader`` gives the batches ``paad-data train`` trains on.
    """

    def __init__(self, dataset: Dataset, name: str, path: Path) -> None:
        self.dataset = dataset
        self.name = name
        self.path = path
        self.table: Any = read_split_table(path)  # the split file, a pyarrow Table
        self._rows: SplitRows | None = None

    def __repr__(self) -> str:
        return f"Subset({self.name!r}: {len(self)} rows, {int(self.flip.sum())} mirrored)"

    def __len__(self) -> int:
        return int(self.table.num_rows)

    def __iter__(self) -> Iterator[Sample]:
        for j in range(len(self)):
            yield self[j]

    def __getitem__(self, j: int) -> Sample:
        row = self.table.slice(_position(j, len(self), "split row"), 1).to_pylist()[0]
        sample = self.dataset.arrays(row[names.COL_SHARD], int(row[names.COL_ROW]),
                                     flip=bool(row[names.COL_FLIP]))
        return {**row, **sample}

    @property
    def rows(self) -> SplitRows:
        """The rows with their labels (read from the shards once)."""
        if self._rows is None:
            if len(self) == 0:
                raise SplitError(f"{self.path}: the split file has no rows")
            self._rows = read_split(self.dataset.path, self.path)
        return self._rows

    @property
    def shard(self) -> npt.NDArray[np.str_]:
        return np.asarray(self.table.column(names.COL_SHARD).to_pylist(), dtype=str)

    @property
    def row(self) -> npt.NDArray[np.int64]:
        return np.asarray(self.table.column(names.COL_ROW).to_numpy(), dtype=np.int64)

    @property
    def flip(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self.table.column(names.COL_FLIP).to_numpy(zero_copy_only=False),
                          dtype=bool)

    @property
    def weight(self) -> npt.NDArray[np.float32]:
        return np.asarray(self.table.column(names.COL_WEIGHT).to_numpy(), dtype=np.float32)

    @property
    def day(self) -> npt.NDArray[np.str_]:
        return np.asarray(self.table.column(names.COL_DAY).to_pylist(), dtype=str)

    @property
    def label(self) -> npt.NDArray[np.uint8]:
        return self.rows.label

    def torch_dataset(
        self, fields: tuple[str, ...] | None = None, *, batch_size: int = 16,
        shuffle: bool = True, seed: int = 0, order: str = "uniform", cache_mb: int = 4096,
    ) -> ChunkStream:
        """The rows as a torch ``IterableDataset`` of whole batches (uint8 images and path
        images, LiDAR in metres, ``label``, ``weight``, ``index``), read by chunk: give it
        to a ``DataLoader`` with ``batch_size=None``. Each iteration is one epoch, in a
        new order when ``shuffle``."""
        from paad_data.model.stream import ChunkStream

        _check_sizes(batch_size=batch_size, cache_mb=cache_mb)
        return ChunkStream(self.dataset.path, self.rows, _fields(fields),
                           batch_size=batch_size, shuffle=shuffle, seed=seed, order=order,
                           cache_mb=cache_mb)

    def loader(
        self, batch_size: int = 16, *, workers: int | None = None, device: Any = "cpu",
        augment: bool = True, seed: int = 0, fields: tuple[str, ...] | None = None,
        order: str = "uniform", cache_mb: int = 4096, kind: str = "auto",
    ) -> EpochLoader:
        """The batches ``paad-data train --seed SEED`` trains on, on ``device``: each
        iteration is one epoch of shuffled rows, as a dict of tensors (``image``
        (B,3,240,320) and ``lidar`` (B,1081) normalised, ``path_image`` (B,1,128,320) in
        [0,1], ``label`` (B,10) uint8, ``weight`` (B,), ``index`` (B,): each row's position
        in this split file). ``augment`` adds the reference's colour jitter to the images;
        ``workers`` and ``kind`` (auto, threads or processes) are train's ``--workers``
        and ``--loader``."""
        import torch

        from paad_data.model.augment import Jitter
        from paad_data.model.device import place
        from paad_data.model.feed import EpochLoader, make_feed

        _check_sizes(batch_size=batch_size, cache_mb=cache_mb,
                     workers=0 if workers is None else workers)
        dev = device if isinstance(device, torch.device) else place(str(device),
                                                                    "resnet18").device
        chosen = _fields(fields)
        jitter = Jitter() if augment and names.ARR_IMAGE in chosen else None
        feed = make_feed(self.dataset.path, self.rows, chosen, batch_size=batch_size,
                         seed=seed, device=dev, workers=workers, jitter=jitter, kind=kind,
                         order=order, cache_mb=cache_mb)
        return EpochLoader(feed)


def _position(i: object, n: int, what: str) -> int:
    """``i`` as a position among ``n`` (negative counts from the end)."""
    if not isinstance(i, int | np.integer):
        raise TypeError(f"{what} {i!r}: give an int position")
    if not -n <= i < n:
        raise IndexError(f"{what} {i} of {n}")
    return int(i) % n


def _check_sizes(*, batch_size: int, cache_mb: int, workers: int = 0) -> None:
    """A loader's sizes, each an int in its range (a UsageError naming the one that is not)."""
    for name, value, low in (("batch_size", batch_size, 1), ("cache_mb", cache_mb, 0),
                             ("workers", workers, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise UsageError(f"{name}={value!r}: give an int of at least {low}")


def _fields(fields: tuple[str, ...] | None) -> tuple[str, ...]:
    """The arrays a loader reads: train's (path image, image, LiDAR) by default."""
    if fields is None:
        return (names.ARR_PATH_IMAGE, names.ARR_IMAGE, names.ARR_LIDAR)
    allowed = (names.ARR_PATH_IMAGE, names.ARR_PATH_XY, names.ARR_IMAGE, names.ARR_LIDAR)
    bad = [f for f in fields if f not in allowed]
    if bad or not fields:
        raise UsageError(f"fields {list(fields)}: choose from {', '.join(allowed)}")
    return tuple(fields)

