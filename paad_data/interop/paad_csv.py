"""The published PAAD dataset format: one CSV of bracketed lists plus one image per row.

This module holds its names and its pure parsing and formatting; ``importer`` reads a CSV
and its image folder into one shard of a paad-data dataset, ``exporter`` writes a dataset
back in the format, so the reference training code reads what paad-data extracted.
"""

from __future__ import annotations

import datetime as dt
import itertools
import logging
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from paad_data import names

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
