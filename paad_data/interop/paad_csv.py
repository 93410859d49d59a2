"""The published PAAD dataset format: one CSV of bracketed lists plus one image per row.

``import_paad`` reads a CSV and its image folder into one shard of a paad-data dataset
(and, given a split name, the published partition under ``splits/published``);
``export_paad`` writes a dataset, or one split file of it, back in that format, so the
reference training code reads what paad-data extracted. The CSV parsing and formatting
are pure; the file I/O sits in the two entry points.
"""

from __future__ import annotations

import csv
import datetime as dt
import itertools
import json
import logging
import os
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

import paad_data
from paad_data import names
from paad_data.config import CameraConfig, ExtractConfig
from paad_data.errors import DatasetError, UsageError
from paad_data.extract.pipeline import array_specs
from paad_data.extract.run import (
    install_shard,
    recover_installs,
    shard_name,
)
from paad_data.render.projection import mirror_sample_arrays, render_path_image
from paad_data.store import layout
from paad_data.store.hashing import recording_sha256
from paad_data.store.index import complete_shards, write_index
from paad_data.store.writer import ShardWriter

log = logging.getLogger(__name__)

F32 = npt.NDArray[np.float32]
U8 = npt.NDArray[np.uint8]
FORMAT_NAME = "paad-csv"
# Imported rows have no time: row i gets start + i / SAMPLE_RATE_HZ, on a placeholder day.
SAMPLE_RATE_HZ = 3.0
PLACEHOLDER_DAYS = {
    names.SPLIT_TRAIN: "1970-01-01", names.SPLIT_TEST: "1970-01-02", names.SPLIT_VAL: "1970-01-03",
}
DEFAULT_PLACEHOLDER_DAY = "1970-01-01"
EXPORT_ALL_STEM = "all"
_MAX_LISTED = 10
_NS = 1_000_000_000


class RowError(ValueError):
    """One CSV row that does not parse; the caller adds its line number."""


@dataclass(frozen=True)
class PaadRow:
    """One parsed datapoint: path (N_PATH_POINTS, 2) with NaN rows past the plan's end."""

    image_name: str
    path_xy: F32
    lidar: F32
    label: U8


@dataclass(frozen=True)
class ImportResult:
    csv: Path
    shard: str
    n_samples: int
    n_anomalous: int
    day: str
    skipped_lines: tuple[int, ...] = ()
    split_folder: Path | None = None


@dataclass(frozen=True)
class ExportResult:
    csv: Path
    images_dir: Path
    n_rows: int
    n_mirrored: int


# ---------------------------------------------------------------- pure parsing and formatting


def _items(text: str | None, column: str) -> list[str]:
    s = (text or "").strip()
    if len(s) < 2 or s[0] != "[" or s[-1] != "]":
        shown = s if len(s) <= 24 else s[:21] + "..."
        raise RowError(f"{column}: {shown!r} is not a bracketed list like [0.2, 0.4]")
    inner = s[1:-1].strip()
    return [p.strip() for p in inner.split(",")] if inner else []


def parse_floats(text: str | None, column: str) -> npt.NDArray[np.float64]:
    """``"[0.2, 0.4]"`` as float64 values; RowError naming the first bad item."""
    items = _items(text, column)
    try:
        return np.array(items, dtype=np.float64).reshape(-1)
    except ValueError:
        for i, item in enumerate(items):
            try:
                float(item)
            except ValueError:
                raise RowError(f"{column}: item {i} ({item!r}) is not a number") from None
        raise  # pragma: no cover - numpy refused what float() accepts


def parse_labels(text: str | None, column: str = names.PAAD_COL_LABEL) -> list[int]:
    """``"[0, 0, 1]"`` as integers 0/1, as the reference reads them (``int``)."""
    out = []
    for i, item in enumerate(_items(text, column)):
        try:
            value = int(item)
        except ValueError:
            raise RowError(f"{column}: item {i} ({item!r}) is not an integer 0 or 1") from None
        if value not in (0, 1):
            raise RowError(f"{column}: item {i} is {value}, expected 0 or 1")
        out.append(value)
    return out


def parse_row(
    fields: Mapping[str, str | None],
    *,
    n_points: int = names.N_PATH_POINTS,
    n_beams: int = names.N_LIDAR_BEAMS,
    horizon: int = names.HORIZON,
) -> PaadRow:
    """One CSV row (column -> text) as arrays; RowError for anything the dataset cannot hold."""
    name = (fields.get(names.PAAD_COL_IMAGE) or "").strip()
    if not name:
        raise RowError(f"{names.PAAD_COL_IMAGE}: empty")
    xs = parse_floats(fields.get(names.PAAD_COL_PATH_X), names.PAAD_COL_PATH_X)
    ys = parse_floats(fields.get(names.PAAD_COL_PATH_Y), names.PAAD_COL_PATH_Y)
    if len(xs) != len(ys):
        raise RowError(f"{names.PAAD_COL_PATH_X} has {len(xs)} points, "
                       f"{names.PAAD_COL_PATH_Y} {len(ys)}")
    if not 1 <= len(xs) <= n_points:
        raise RowError(f"{names.PAAD_COL_PATH_X}: {len(xs)} points, expected 1 to {n_points}")
    if not (np.isfinite(xs).all() and np.isfinite(ys).all()):
        raise RowError("the path holds a value that is not finite")
    lidar = parse_floats(fields.get(names.PAAD_COL_LIDAR), names.PAAD_COL_LIDAR)
    if len(lidar) != n_beams:
        raise RowError(f"{names.PAAD_COL_LIDAR}: {len(lidar)} ranges, expected {n_beams}")
    label = parse_labels(fields.get(names.PAAD_COL_LABEL))
    if len(label) != horizon:
        raise RowError(f"{names.PAAD_COL_LABEL}: {len(label)} entries, expected {horizon}")
    if any(a > b for a, b in itertools.pairwise(label)):
        raise RowError(f"{names.PAAD_COL_LABEL}: {label} falls from 1 to 0; failure labels "
                       "stay 1 after the failure")
    path = np.full((n_points, 2), np.nan, dtype=np.float32)
    path[: len(xs), 0] = xs
    path[: len(xs), 1] = ys
    return PaadRow(name, path, lidar.astype(np.float32), np.asarray(label, dtype=np.uint8))


def reference_path_xy(path_xy: npt.NDArray[np.floating]) -> F32:
    """The path as the reference projects it: the forward coordinate taken as ``|x|``."""
    out = np.asarray(path_xy, dtype=np.float32).copy()
    out[..., 0] = np.abs(out[..., 0])
    return out


def format_floats(values: npt.ArrayLike) -> str:
    """``[0.2, 0.4]``: each value's shortest text that reads back as the same float32."""
    return "[" + ", ".join(str(np.float32(v)) for v in np.asarray(values).reshape(-1)) + "]"


def format_labels(values: npt.ArrayLike) -> str:
    return "[" + ", ".join(str(int(v)) for v in np.asarray(values).reshape(-1)) + "]"


def row_fields(image_name: str, path_xy: F32, lidar: F32, label: U8) -> dict[str, str]:
    """The CSV row of one datapoint; path rows past the plan's end (NaN) are left out."""
    path = np.asarray(path_xy, dtype=np.float32)
    path = path[np.isfinite(path).all(axis=1)]
    return {
        names.PAAD_COL_IMAGE: image_name,
        names.PAAD_COL_PATH_X: format_floats(path[:, 0]),
        names.PAAD_COL_PATH_Y: format_floats(path[:, 1]),
        names.PAAD_COL_LIDAR: format_floats(lidar),
        names.PAAD_COL_LABEL: format_labels(label),
    }


def placeholder_day(split_name: str | None) -> str:
    """The day given to every row of an imported CSV (the published rows carry no time)."""
    return PLACEHOLDER_DAYS.get(split_name or "", DEFAULT_PLACEHOLDER_DAY)


def day_start_ns(day: str) -> int:
    """Midnight UTC of ``day``, so that ``paad-data split`` finds the same day again."""
    start = dt.datetime.fromisoformat(day).replace(tzinfo=dt.UTC)
    return int(start.timestamp()) * _NS


# ---------------------------------------------------------------- import


def _read_image(path: Path, camera: CameraConfig) -> U8:
    import cv2

    if not path.is_file():
        raise RowError(f"image {path} not found")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise RowError(f"image {path} does not decode")
    if bgr.shape[:2] != (camera.height_px, camera.width_px):
        raise RowError(f"image {path} is {bgr.shape[1]} x {bgr.shape[0]}, expected "
                       f"{camera.width_px} x {camera.height_px}")
    return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def _check_inputs(csv_path: Path, images_dir: Path, split_name: str | None) -> None:
    if not csv_path.is_file():
        raise UsageError(f"{csv_path}: no such CSV file")
    if not images_dir.is_dir():
        raise UsageError(f"{images_dir}: no such image folder")
    if split_name is not None and split_name not in PLACEHOLDER_DAYS:
        raise UsageError(f"--split-name {split_name!r}: use one of "
                         f"{', '.join(PLACEHOLDER_DAYS)}")


def _bad_rows_message(csv_path: Path, bad: list[tuple[int, str]]) -> str:
    shown = "; ".join(f"line {line}: {why}" for line, why in bad[:_MAX_LISTED])
    more = f"; ... ({len(bad)} in all)" if len(bad) > _MAX_LISTED else ""
    return (f"{csv_path}: {len(bad)} row(s) do not parse: {shown}{more}; fix them, or pass "
            "--skip-bad to import the others")


def _imported_shard_of(dataset: Path, csv_path: Path) -> str | None:
    """The shard an earlier import of the same CSV path wrote, if any (it gets replaced)."""
    wanted = str(csv_path.resolve())
    for shard in complete_shards(dataset):
        attrs = layout.open_shard(dataset, shard).attrs.asdict()
        if (attrs.get(names.ATTR_RECORDING) or {}).get("path") == wanted:
            return shard
    return None


def _import_attrs(
    csv_path: Path, images_dir: Path, sha: str, config: ExtractConfig, *,
    split_name: str | None, day: str, image_names: list[str], skipped: list[int],
) -> dict[str, Any]:
    stat = csv_path.stat()
    column = {"type": f"{FORMAT_NAME} column"}
    return {
        names.ATTR_RECORDING: {"path": str(csv_path.resolve()), "name": csv_path.name,
                               "size": stat.st_size, "sha256": sha, "mtime_ns": stat.st_mtime_ns},
        names.ATTR_DAY: day,
        names.ATTR_START_NS: day_start_ns(day),
        names.ATTR_TOPICS: {
            "camera": {"topic": names.PAAD_COL_IMAGE, "type": f"{FORMAT_NAME} image file"},
            "lidar": {"topic": names.PAAD_COL_LIDAR, **column},
            "plan": {"topic": f"{names.PAAD_COL_PATH_X},{names.PAAD_COL_PATH_Y}", **column},
            "mode": {"topic": names.PAAD_COL_LABEL, **column},
        },
        names.ATTR_CONFIG: config.to_dict(),
        names.ATTR_CONFIG_HASH: config.sha256(),
        names.ATTR_VERSION: paad_data.__version__,
        names.ATTR_DROPS: {},
        names.ATTR_SKIPS: {"bad_row": len(skipped)} if skipped else {},
        names.ATTR_N_SAMPLES: len(image_names),
        names.ATTR_SOURCE: {
            "format": FORMAT_NAME, "csv": str(csv_path.resolve()),
            "images_dir": str(images_dir.resolve()), "split": split_name,
            "skipped_lines": skipped, "image_names": image_names,
        },
    }


@dataclass
class _Rows:
    """What one pass over the CSV wrote and found."""

    image_names: list[str]
    bad: list[tuple[int, str]]
    n_anomalous: int = 0


def _read_header(csv_path: Path, reader: csv.DictReader[str]) -> None:
    missing = [c for c in names.PAAD_CSV_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise DatasetError(f"{csv_path}: header lacks column(s) {', '.join(missing)}; "
                           f"expected {', '.join(names.PAAD_CSV_COLUMNS)}")


def _write_rows(
    csv_path: Path, images_dir: Path, writer: ShardWriter, config: ExtractConfig, *,
    day: str, skip_bad: bool, progress: Callable[[int], None] | None,
) -> _Rows:
    """Parse every row, appending the good ones; once a row is bad (and not skipped) only
    the errors are gathered, since the import fails."""
    cam = config.camera
    out = _Rows([], [])
    start_ns = day_start_ns(day)
    with csv_path.open(newline="", encoding="utf-8") as src:
        reader = csv.DictReader(src)
        _read_header(csv_path, reader)
        for fields in reader:
            try:
                row = parse_row(fields, n_points=cam.n_path_points,
                                n_beams=config.topics.lidar.n_beams,
                                horizon=config.sampling.horizon)
                image = _read_image(images_dir / row.image_name, cam)
            except RowError as err:
                out.bad.append((reader.line_num, str(err)))
                continue
            if out.bad and not skip_bad:
                continue
            stamp = start_ns + round(len(out.image_names) * _NS / SAMPLE_RATE_HZ)
            writer.append({
                names.ARR_IMAGE: image,
                names.ARR_PATH_IMAGE: render_path_image(reference_path_xy(row.path_xy), cam),
                names.ARR_PATH_XY: row.path_xy,
                names.ARR_LIDAR: row.lidar,
                names.ARR_LABEL: row.label,
                names.ARR_STAMP: np.int64(stamp),
            })
            out.image_names.append(row.image_name)
            out.n_anomalous += int(row.label.any())
            if progress is not None:
                progress(len(out.image_names))
    if out.bad and not skip_bad:
        raise DatasetError(_bad_rows_message(csv_path, out.bad))
    if not out.image_names:
        raise DatasetError(f"{csv_path}: no datapoint to import "
                           f"({len(out.bad)} bad row(s) skipped)")
    for line, why in out.bad:
        log.warning("%s: line %d skipped: %s", csv_path, line, why)
    return out


def import_paad(
    csv_path: Path,
    images_dir: Path,
    dataset: Path,
    *,
    split_name: str | None = None,
    skip_bad: bool = False,
    config: ExtractConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> ImportResult:
    """Import one published CSV (and its images) as one shard of ``dataset``.

    Every bad row is gathered and reported by line number in one DatasetError; with
    ``skip_bad`` they are skipped and counted instead. Nothing is installed unless complete.
    """
    config = config or ExtractConfig()
    csv_path, images_dir = Path(csv_path), Path(images_dir)
    _check_inputs(csv_path, images_dir, split_name)
    day = placeholder_day(split_name)
    shards = layout.shards_dir(dataset)
    shards.mkdir(parents=True, exist_ok=True)
    if recover_installs(dataset):
        write_index(dataset)
    tmp = shards / f"{names.TMP_PREFIX}import-{csv_path.stem}{names.SHARD_SUFFIX}"
    if tmp.exists():
        shutil.rmtree(tmp)
    writer = ShardWriter(tmp, array_specs(config), config.output.chunk_samples,
                         config.output.compressor)
    try:
        rows = _write_rows(csv_path, images_dir, writer, config, day=day, skip_bad=skip_bad,
                           progress=progress)
        skipped = [line for line, _ in rows.bad]
        sha = recording_sha256(csv_path)
        writer.close(_import_attrs(csv_path, images_dir, sha, config, split_name=split_name,
                                   day=day, image_names=rows.image_names, skipped=skipped))
    except BaseException:
        writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    name = shard_name(csv_path, sha)
    install_shard(dataset, tmp, name, _imported_shard_of(dataset, csv_path))
    write_index(dataset)
    folder = write_published_split(dataset)
    log.info("%s: %d datapoints into shard %s", csv_path, len(rows.image_names), name)
    return ImportResult(csv_path, name, len(rows.image_names), rows.n_anomalous, day,
                        tuple(skipped), folder)


def write_published_split(dataset: Path) -> Path | None:
    """Rebuild ``splits/published`` from every imported shard that has a split name.

    One file per split name, each row once, unmirrored, weight 1: the published partition.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from paad_data.split.assign import counts

    by_split: dict[str, list[str]] = {}
    for shard in complete_shards(dataset):
        source = layout.open_shard(dataset, shard).attrs.asdict().get(names.ATTR_SOURCE) or {}
        if source.get("format") == FORMAT_NAME and source.get("split"):
            by_split.setdefault(str(source["split"]), []).append(shard)
    if not by_split:
        return None
    index = layout.read_index(dataset)
    shard_col = np.asarray(index[names.COL_SHARD].to_pylist(), dtype=str)
    final = layout.split_dir(dataset, names.PUBLISHED_SPLIT_NAME)
    tmp = final.with_name(f"{names.TMP_PREFIX}{final.name}-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    summary_splits: dict[str, Any] = {}
    for split, members in sorted(by_split.items()):
        rows = np.flatnonzero(np.isin(shard_col, members))
        table = index.take(pa.array(rows))
        table = table.append_column(names.COL_FLIP, pa.array(np.zeros(len(rows), bool)))
        table = table.append_column(names.COL_WEIGHT, pa.array(np.ones(len(rows), np.float32)))
        pq.write_table(table, tmp / f"{split}.parquet")
        day = np.asarray(table[names.COL_DAY].to_pylist(), dtype=str)
        rec = np.asarray(table[names.COL_RECORDING].to_pylist(), dtype=str)
        anomalous = table[names.COL_ANOMALOUS].to_numpy(zero_copy_only=False).astype(bool)
        c = counts(day, rec, anomalous, np.zeros(len(rows), bool))
        summary_splits[split] = {"days": sorted(set(day.tolist())), "normal_keep_every": 1,
                                 "before": c, "after": c}
    summary = {
        "format_version": names.DATASET_FORMAT_VERSION, "dataset": str(dataset.resolve()),
        "index_rows": int(index.num_rows), "tz": "UTC", "balance": "none", "seed": 0,
        "source": "published PAAD partition (paad-data import-paad --split-name)",
        "splits": summary_splits, "warnings": [], "day_overrides": {},
    }
    (tmp / names.SPLIT_SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n",
                                                encoding="utf-8")
    old = final.with_name(f"{names.TMP_PREFIX}{final.name}-old-{os.getpid()}")
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    return final


# ---------------------------------------------------------------- export


def _export_rows(dataset: Path, split_file: Path | None) -> tuple[Any, str]:
    """The (shard, row, flip) table to export and the stem of the output names."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if split_file is None:
        index = layout.read_index(dataset)
        flips = pa.array(np.zeros(index.num_rows, bool))
        return index.append_column(names.COL_FLIP, flips), EXPORT_ALL_STEM
    if not Path(split_file).is_file():
        raise UsageError(f"{split_file}: no such split file; see `paad-data split`")
    layout.require_dataset(dataset)
    try:
        table = pq.read_table(split_file)
    except Exception as err:  # pyarrow raises several unrelated types for damaged files
        raise DatasetError(f"{split_file}: unreadable split file: {err}") from err
    missing = [c for c in (names.COL_SHARD, names.COL_ROW, names.COL_FLIP)
               if c not in table.column_names]
    if missing:
        raise DatasetError(f"{split_file}: column(s) {', '.join(missing)} missing; "
                           "write it again with `paad-data split`")
    return table, Path(split_file).stem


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
                image, xy, lidar = s[names.ARR_IMAGE], s[names.ARR_PATH_XY], s[names.ARR_LIDAR]
                if flip:
                    image, _, xy, lidar = mirror_sample_arrays(image, xy, lidar,
                                                               cache.camera(shard))
                    n_mirrored += 1
                if shard not in original:
                    original[shard] = cache.image_names(shard)
                name = _image_name(original[shard], shard, int(row), bool(flip), used)
                if not cv2.imwrite(str(images / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_PNG_COMPRESSION, 1]):
                    raise DatasetError(f"{images / name}: cannot be written; check the folder")
                out.writerow(row_fields(name, xy, lidar, s[names.ARR_LABEL]))
                if progress is not None:
                    progress(i + 1)
        tmp.replace(target)
    finally:
        tmp.unlink(missing_ok=True)
    return ExportResult(target, images, len(rows), n_mirrored)


def _image_name(original: list[str], shard: str, row: int, flip: bool, used: set[str]) -> str:
    """The imported file's own name (as .png) where known and free, else shard_row[_flip]."""
    name = ""
    if not flip and row < len(original):
        name = str(Path(original[row]).with_suffix(".png"))
    if not name or name in used or Path(name).name != name:
        name = f"{shard}_{row:06d}{'_flip' if flip else ''}.png"
    used.add(name)
    return name

