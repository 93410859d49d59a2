"""``paad-data export-paad``: a dataset, or one split file of it, as the published PAAD
CSV and image folder, which the authors' loader reads."""

from __future__ import annotations

import csv
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from paad_data import names
from paad_data.config import CameraConfig
from paad_data.errors import DatasetError
from paad_data.interop.paad_csv import (
    EXPORT_ALL_STEM,
    row_fields,
)
from paad_data.render.projection import mirror_sample_arrays
from paad_data.store import layout
from paad_data.store.frames import damaged_frame, frame_at, frame_decodes
from paad_data.store.splits import rows_table

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExportResult:
    csv: Path
    images_dir: Path
    n_rows: int
    n_mirrored: int


def _export_rows(dataset: Path, split_file: Path | None) -> tuple[Any, str]:
    """The (shard, row, flip) table to export and the stem of the output names."""
    table = rows_table(dataset, split_file)
    return table, EXPORT_ALL_STEM if split_file is None else Path(split_file).stem


class _ChunkCache:
    """The decoded chunk last read per shard: exports read whole chunks, never single rows."""

    def __init__(self, dataset: Path) -> None:
        self.dataset = dataset
        self.groups: dict[str, Any] = {}
        self.chunks: dict[str, tuple[int, dict[str, Any]]] = {}

    def sample(self, shard: str, row: int) -> dict[str, Any]:
        group = self.groups.get(shard)
        if group is None:
            group = self.groups[shard] = layout.open_shard(self.dataset, shard)
        n = int(group[names.ARR_STAMP].shape[0])
        if not 0 <= row < n:
            raise DatasetError(f"shard {shard}: row {row} beyond its {n} samples; the split "
                               "file is stale: rerun `paad-data split`")
        step = int(group[names.ARR_IMAGE].chunks[0])
        chunk = row // step
        cached = self.chunks.get(shard)
        if cached is None or cached[0] != chunk:
            sl = slice(chunk * step, min((chunk + 1) * step, n))
            arrays = (names.ARR_IMAGE, names.ARR_PATH_XY, names.ARR_LIDAR, names.ARR_LABEL)
            cached = (chunk, {a: np.asarray(group[a][sl]) for a in arrays})
            self.chunks[shard] = cached
        return {a: v[row - cached[0] * step] for a, v in cached[1].items()}

    def image_names(self, shard: str) -> list[str]:
        self.sample(shard, 0)
        source = self.groups[shard].attrs.asdict().get(names.ATTR_SOURCE) or {}
        return list(source.get("image_names") or [])

    def camera(self, shard: str) -> CameraConfig:
        self.sample(shard, 0)
        stored = (self.groups[shard].attrs.asdict().get(names.ATTR_CONFIG) or {}).get("camera")
        return CameraConfig(**stored) if stored else CameraConfig()


def export_paad(
    dataset: Path,
    out_dir: Path,
    *,
    split_file: Path | None = None,
    progress: Callable[[int], None] | None = None,
) -> ExportResult:
    """Write ``labeled_data_<stem>.csv`` and ``images_<stem>/`` (PNG) under ``out_dir``.

    ``stem`` is the split file's name (``train``...), or ``all`` for the whole dataset.
    Mirrored split rows are written mirrored. The CSV is written last, under a temporary
    name renamed when complete.
    """
    import cv2

    table, stem = _export_rows(dataset, split_file)
    out_dir = Path(out_dir)
    images = out_dir / f"{names.PAAD_IMAGES_PREFIX}{stem}"
    target = out_dir / f"{names.PAAD_CSV_PREFIX}{stem}.csv"
    images.mkdir(parents=True, exist_ok=True)
    cache = _ChunkCache(dataset)
    used: set[str] = set()
    original: dict[str, list[str]] = {}
    tmp = target.with_name(f"{names.TMP_PREFIX}{target.name}")
    n_mirrored = 0
    shards = table[names.COL_SHARD].to_pylist()
    rows = table[names.COL_ROW].to_pylist()
    flips = table[names.COL_FLIP].to_pylist()
    try:
        with tmp.open("w", newline="", encoding="utf-8") as dst:
            out = csv.DictWriter(dst, fieldnames=list(names.PAAD_CSV_COLUMNS))
            out.writeheader()
            for i, (shard, row, flip) in enumerate(zip(shards, rows, flips, strict=True)):
                s = cache.sample(shard, int(row))
                stored, xy, lidar = s[names.ARR_IMAGE], s[names.ARR_PATH_XY], s[names.ARR_LIDAR]
                # A stored JPEG/PNG file is written as it is (once checked to decode),
                # unless the row is mirrored.
                where = layout.shard_path(dataset, shard)
                source = None if flip else _stored_file(stored)
                if source is not None and not frame_decodes(source[0]):
                    raise damaged_frame(where, int(row), ValueError(
                        "the stored frame does not decode"))
                image = frame_at(stored, where, int(row)) if source is None else None
                if flip:
                    assert image is not None
                    image, _, xy, lidar = mirror_sample_arrays(image, xy, lidar,
                                                               cache.camera(shard))
                    n_mirrored += 1
                if shard not in original:
                    original[shard] = cache.image_names(shard)
                suffix = source[1] if source is not None else ".png"
                name = _image_name(original[shard], shard, int(row), bool(flip), used,
                                   suffix=suffix)
                if source is not None:
                    _write_file(images / name, source[0])
                elif image is None:
                    raise AssertionError("a decoded frame to write")
                elif not cv2.imwrite(str(images / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                                     [cv2.IMWRITE_PNG_COMPRESSION, 1]):
                    raise DatasetError(f"{images / name}: cannot be written; check the folder")
                out.writerow(row_fields(name, xy, lidar, s[names.ARR_LABEL]))
                if progress is not None:
                    progress(i + 1)
        tmp.replace(target)
    finally:
        tmp.unlink(missing_ok=True)
    return ExportResult(target, images, len(rows), n_mirrored)


def _stored_file(stored: Any) -> tuple[bytes, str] | None:
    """A source dataset's stored frame as ``(bytes, suffix)`` where it is a PNG or JPEG
    file; None for decoded pixels."""
    if isinstance(stored, np.ndarray) and stored.dtype == np.uint8:
        return None
    data = bytes(stored.item() if isinstance(stored, np.ndarray) else stored)
    if data.startswith(b"\x89PNG"):
        return data, ".png"
    if data.startswith(b"\xff\xd8"):
        return data, ".jpg"
    return None


def _write_file(target: Path, data: bytes) -> None:
    try:
        target.write_bytes(data)
    except OSError as err:
        raise DatasetError(f"{target}: cannot be written ({err}); check the folder") from err


def _image_name(original: list[str], shard: str, row: int, flip: bool, used: set[str], *,
                suffix: str = ".png") -> str:
    """The imported file's own name (with ``suffix``, the stored file's kind) where known
    and free, else shard_row[_flip]."""
    name = ""
    if not flip and row < len(original):
        name = str(Path(original[row]).with_suffix(suffix))
    if not name or name in used or Path(name).name != name:
        name = f"{shard}_{row:06d}{'_flip' if flip else ''}{suffix}"
    used.add(name)
    return name

