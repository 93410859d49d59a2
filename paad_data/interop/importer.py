"""``paad-data import-paad``: a published PAAD CSV and its image folder into one shard of
a dataset, and, given a split name, the published partition under ``splits/published``."""

from __future__ import annotations

import csv
import json
import logging
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import paad_data
from paad_data import names
from paad_data.config import CameraConfig, ExtractConfig, OutputConfig
from paad_data.errors import DatasetError, UsageError
from paad_data.extraction.pipeline import array_specs
from paad_data.extraction.shard import shard_name
from paad_data.interop.paad_csv import (
    _MAX_LISTED,
    FORMAT_NAME,
    PLACEHOLDER_DAYS,
    SAMPLE_RATE_HZ,
    U8,
    RowError,
    day_start_ns,
    parse_row,
    placeholder_day,
    reference_path_xy,
)
from paad_data.render.projection import render_path_image
from paad_data.store import layout
from paad_data.store.atomic import replace_folder
from paad_data.store.frames import cv2_frame_flags, encode_frame, frame_decodes, frame_size
from paad_data.store.hashing import recording_sha256
from paad_data.store.index import complete_shards, write_index
from paad_data.store.install import NewDataset, install_shard, recover_installs
from paad_data.store.writer import ShardWriter

log = logging.getLogger(__name__)
_NS = 1_000_000_000


@dataclass(frozen=True)
class ImportResult:
    csv: Path
    shard: str
    n_samples: int
    n_anomalous: int
    day: str
    skipped_lines: tuple[int, ...] = ()
    split_folder: Path | None = None


def _read_image(path: Path, camera: CameraConfig, output: OutputConfig) -> U8 | bytes:
    """The row's image as the shard stores it: with ``output.image = "source"`` the file's
    own bytes where it is a PNG or JPEG of the camera's size that decodes (the published
    PNGs, as they are), else (another format cv2 reads) encoded once; decoded RGB with
    ``"raw"``. RowError for a missing, undecodable or wrongly sized file."""
    import cv2

    if not path.is_file():
        raise RowError(f"image {path} not found")
    if output.image == "source":
        data = path.read_bytes()
        size = frame_size(data)
        if size == (camera.width_px, camera.height_px) and frame_decodes(data):
            return data
        if size is not None and frame_decodes(data):
            raise RowError(f"image {path} is {size[0]} x {size[1]}, expected "
                           f"{camera.width_px} x {camera.height_px}")
    bgr = cv2.imread(str(path), cv2_frame_flags())
    if bgr is None:
        raise RowError(f"image {path} does not decode")
    if bgr.shape[:2] != (camera.height_px, camera.width_px):
        raise RowError(f"image {path} is {bgr.shape[1]} x {bgr.shape[0]}, expected "
                       f"{camera.width_px} x {camera.height_px}")
    rgb: U8 = np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)
    if output.image == "source":
        return encode_frame(rgb, output.image_reencode, output.jpeg_quality)
    return rgb


def _check_inputs(csv_path: Path, images_dir: Path, split_name: str | None) -> None:
    from paad_data.paths import require_file

    require_file(csv_path, "a CSV file", inside=[p.name for p in sorted(csv_path.glob("*.csv"))],
                 hint="give the published CSV (labeled_data_*.csv)")
    if not csv_path.is_file():
        raise UsageError(f"{csv_path}: no such CSV file")
    if images_dir.is_file():
        raise UsageError(f"{images_dir} is a file, not an image folder; give the folder of the "
                         "images the CSV names (images_*/)")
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
        try:
            _read_header(csv_path, reader)
            for fields in reader:
                try:
                    row = parse_row(fields, n_points=cam.n_path_points,
                                    n_beams=config.topics.lidar.n_beams,
                                    horizon=config.sampling.horizon)
                    image = _read_image(images_dir / row.image_name, cam, config.output)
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
        except UnicodeDecodeError:  # a binary file given for the CSV (text is read in blocks)
            where = f"after line {reader.line_num}" if reader.line_num else "in its first line"
            raise DatasetError(f"{csv_path}: not a text CSV file (bytes that are not UTF-8 "
                               f"{where}); give the published CSV (labeled_data_*.csv)") from None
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
    created = NewDataset(dataset)  # a first import that fails leaves no dataset folder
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
        created.discard_if_empty()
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

    One file per split name: the published partition. The ``train`` split is balanced as
    the reference loader balances a training CSV when it reads it (every anomaly plus its
    mirror, every k-th normal with k = round(N / 2F) - 1, ``split.balance``); the others
    keep each row once, unmirrored, weight 1.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from paad_data.splitting.assign import counts
    from paad_data.splitting.balance import Balance, balance, untouched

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
        day = np.asarray(table[names.COL_DAY].to_pylist(), dtype=str)
        rec = np.asarray(table[names.COL_RECORDING].to_pylist(), dtype=str)
        anomalous = table[names.COL_ANOMALOUS].to_numpy(zero_copy_only=False).astype(bool)
        sel = (balance(rec, anomalous, Balance.PAAD) if split == names.SPLIT_TRAIN
               else untouched(len(rows)))
        out = table.take(pa.array(sel.rows))
        out = out.append_column(names.COL_FLIP, pa.array(sel.flip))
        out = out.append_column(names.COL_WEIGHT, pa.array(sel.weight))
        pq.write_table(out, tmp / f"{split}.parquet")
        before = counts(day, rec, anomalous, np.zeros(len(rows), bool))
        after = counts(day[sel.rows], rec[sel.rows], anomalous[sel.rows], sel.flip)
        summary_splits[split] = {"days": sorted(set(day.tolist())), "normal_keep_every": sel.k,
                                 "before": before, "after": after}
    summary = {
        "format_version": names.DATASET_FORMAT_VERSION, "dataset": str(dataset.resolve()),
        "index_rows": int(index.num_rows), "tz": "UTC",
        "balance": "paad" if names.SPLIT_TRAIN in by_split else "none", "seed": 0,
        "source": "published PAAD partition (paad-data import-paad --split-name)",
        "splits": summary_splits, "warnings": [], "day_overrides": {},
    }
    (tmp / names.SPLIT_SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n",
                                                encoding="utf-8")
    replace_folder(tmp, final)
    return final


