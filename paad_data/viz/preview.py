"""Datapoint pictures, as the paper's figures show them: the camera image with the planned
path drawn on it (green to red by the failure label of each step, a red cross at the first
failure step) and beside it the LiDAR scan seen from above, with the robot as a triangle.

The drawing functions take arrays and return RGB arrays; ``preview_dataset`` is the I/O
edge that picks datapoints from a dataset or split file and writes the grid as a PNG.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.config import CameraConfig
from paad_data.errors import DatasetError, UsageError
from paad_data.render.projection import mirror_sample_arrays, project_path
from paad_data.store import layout
from paad_data.store.frames import frame_at
from paad_data.store.layout import shard_camera
from paad_data.store.splits import rows_table

U8 = npt.NDArray[np.uint8]
RGB = tuple[int, int, int]

LIDAR_PX = 240  # the LiDAR panel is square, as tall as the camera image
LIDAR_RANGE_M = 3.0  # ranges are clipped here; the panel shows 1 m behind to 3 m ahead
LIDAR_ANGLE_MIN_DEG = -135.0  # beam 0; the beams sweep counter-clockwise (right to left)
LIDAR_FOV_DEG = 270.0
CAPTION_PX = 20
GAP_PX = 4
HEADER_PX = 26
PATH_PX = 3  # drawn path thickness
BACKGROUND: RGB = (28, 28, 28)
INK: RGB = (235, 235, 235)
DIM: RGB = (120, 120, 120)
ROBOT: RGB = (40, 150, 255)
CROSS: RGB = (255, 0, 0)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_LIMIT_PX = 1 << 14


class Which(StrEnum):
    """Which datapoints a preview draws from."""

    ANY = "any"
    ANOMALOUS = "anomalous"
    NORMAL = "normal"
    MIXED = "mixed"  # half anomalous where there are enough


@dataclass(frozen=True)
class Datapoint:
    """What one tile shows: a sample's arrays (mirrored already if it is used mirrored)."""

    image: U8
    path_xy: npt.NDArray[np.float32]
    lidar: npt.NDArray[np.float32]
    label: npt.NDArray[np.uint8]
    caption: str = ""


@dataclass(frozen=True)
class PreviewResult:
    path: Path
    size: tuple[int, int]  # width, height in pixels
    rows: list[tuple[str, int, bool]] = field(default_factory=list)  # (shard, row, flip)


# ---------------------------------------------------------------- pure drawing


def step_colour(score: float) -> RGB:
    """Green (0) through yellow to red (1): a label or a predicted failure probability."""
    s = min(max(float(score), 0.0), 1.0)
    if s <= 0.5:
        t = s / 0.5
        return (round(255 * t), round(200 + 20 * t), 0)
    t = (s - 0.5) / 0.5
    return (round(255 - 25 * t), round(220 * (1 - t)), 0)


def path_points(path_xy: npt.ArrayLike, camera: CameraConfig = CameraConfig()
                ) -> list[tuple[int, float, float]]:
    """``(point index, u, v)`` of every path point that project_path puts in the image plane."""
    pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    out = []
    for i in range(len(pts)):
        uv = project_path(pts[i : i + 1], camera)
        if len(uv):
            out.append((i, float(uv[0, 0]), float(uv[0, 1])))
    return out


def _pixel(u: float, v: float) -> tuple[int, int]:
    return (round(min(max(u, -_LIMIT_PX), _LIMIT_PX)),
            round(min(max(v, -_LIMIT_PX), _LIMIT_PX)))


def point_scores(scores: npt.ArrayLike, n_points: int) -> npt.NDArray[np.float64]:
    """The score of each path point: label entries 1..n go with points 0..n-1 (step k of the
    horizon is k time steps ahead, and point 0 is one step, 0.2 m, ahead)."""
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    out = np.zeros(n_points)
    usable = s[1 : n_points + 1]
    out[: len(usable)] = usable
    return out


def draw_path(canvas: U8, path_xy: npt.ArrayLike, scores: npt.ArrayLike,
              camera: CameraConfig = CameraConfig(), *, cross: bool = True) -> U8:
    """Draw the path on ``canvas`` (an RGB camera image, in place) and return it.

    Each segment takes the colour of the step it leads to; a red cross marks the first
    point whose score is >= 0.5, clamped into the image when it lies below the view.
    """
    pts = path_points(path_xy, camera)
    per_point = point_scores(scores, len(np.asarray(path_xy).reshape(-1, 2)))
    for (_, u0, v0), (j, u1, v1) in itertools.pairwise(pts):
        cv2.line(canvas, _pixel(u0, v0), _pixel(u1, v1), step_colour(per_point[j]), PATH_PX,
                 cv2.LINE_AA)
    for i, u, v in pts:
        cv2.circle(canvas, _pixel(u, v), PATH_PX, step_colour(per_point[i]), -1, cv2.LINE_AA)
    failing = [(i, u, v) for i, u, v in pts if per_point[i] >= 0.5]
    if cross and (failing or per_point.max(initial=0.0) >= 0.5):
        _, u, v = failing[0] if failing else pts[-1] if pts else (0, camera.cx_px, 1e9)
        h, w = canvas.shape[:2]
        cu, cv_ = _pixel(min(max(u, 8), w - 9), min(max(v, 8), h - 9))
        for du in (-1, 1):
            cv2.line(canvas, (cu - 7, cv_ - 7 * du), (cu + 7, cv_ + 7 * du), (255, 255, 255), 5)
            cv2.line(canvas, (cu - 7, cv_ - 7 * du), (cu + 7, cv_ + 7 * du), CROSS, 3)
    return canvas


def lidar_view(ranges_m: npt.ArrayLike, size_px: int = LIDAR_PX,
               range_m: float = LIDAR_RANGE_M) -> U8:
    """The scan from above, forward up and left to the left: beam 0 at -135 deg (behind
    right), ranges clipped to ``range_m`` (clipped beams dim), rings at 1 m steps."""
    img = np.zeros((size_px, size_px, 3), dtype=np.uint8)
    scale = size_px / (range_m + 1.0)
    cx, cy = size_px / 2.0, size_px - scale  # the robot: 1 m from the bottom edge
    for ring_m in range(1, int(range_m) + 1):
        cv2.circle(img, _pixel(cx, cy), round(ring_m * scale), (55, 55, 55), 1, cv2.LINE_AA)
    ranges = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
    n = len(ranges)
    if n:
        step = math.radians(LIDAR_FOV_DEG) / max(n - 1, 1)
        theta = math.radians(LIDAR_ANGLE_MIN_DEG) + step * np.arange(n)
        for edge in (theta[0], theta[-1]):
            end = (cx - math.sin(edge) * range_m * scale, cy - math.cos(edge) * range_m * scale)
            cv2.line(img, _pixel(cx, cy), _pixel(*end), (55, 55, 55), 1, cv2.LINE_AA)
        r = np.where(np.isfinite(ranges), ranges, range_m)
        valid = r > 0
        clipped = r >= range_m
        r = np.minimum(r, range_m)
        cols = np.round(cx - r * np.sin(theta) * scale).astype(np.int64)
        rows = np.round(cy - r * np.cos(theta) * scale).astype(np.int64)
        inside = valid & (cols >= 0) & (cols < size_px) & (rows >= 0) & (rows < size_px)
        for sel, colour in ((inside & clipped, DIM), (inside & ~clipped, INK)):
            img[rows[sel], cols[sel]] = colour
            img[np.minimum(rows[sel] + 1, size_px - 1), cols[sel]] = colour
    tri = np.array([[cx, cy - 9], [cx - 6, cy + 6], [cx + 6, cy + 6]]).round().astype(np.int32)
    cv2.fillPoly(img, [tri], ROBOT, cv2.LINE_AA)
    _text(img, f"{range_m:g} m", (4, 14), DIM)
    return img


def _text(img: U8, text: str, origin: tuple[int, int], colour: RGB = INK,
          scale: float = 0.4) -> None:
    cv2.putText(img, text, origin, _FONT, scale, colour, 1, cv2.LINE_AA)


def label_strip(label: npt.ArrayLike, cell_px: int = 10) -> U8:
    """The label vector as a row of cells, green 0 and red 1 (step 0 on the left)."""
    values = np.asarray(label, dtype=np.float64).reshape(-1)
    strip = np.zeros((cell_px, cell_px * len(values), 3), dtype=np.uint8)
    for k, value in enumerate(values):
        strip[1:-1, k * cell_px + 1 : (k + 1) * cell_px - 1] = step_colour(value)
    return strip


def datapoint_tile(point: Datapoint, camera: CameraConfig = CameraConfig()) -> U8:
    """One tile: camera image with the path (at 1:1, at the top left), the LiDAR panel to
    its right and a caption strip below with the label cells."""
    h, w = camera.height_px, camera.width_px
    tile = np.full((h + CAPTION_PX, w + LIDAR_PX, 3), BACKGROUND, dtype=np.uint8)
    tile[:h, :w] = draw_path(np.ascontiguousarray(point.image).copy(), point.path_xy,
                             point.label, camera)
    tile[: min(h, LIDAR_PX), w:] = lidar_view(point.lidar)[: min(h, LIDAR_PX)]
    strip = label_strip(point.label)
    x0 = tile.shape[1] - strip.shape[1] - 4
    y0 = h + (CAPTION_PX - strip.shape[0]) // 2
    tile[y0 : y0 + strip.shape[0], x0 : x0 + strip.shape[1]] = strip
    _text(tile, point.caption, (4, h + 14))
    return tile


def tile_grid(tiles: Sequence[U8], cols: int, title: str = "") -> U8:
    """Tiles of one size in rows of ``cols``, ``GAP_PX`` apart, under a title bar."""
    th, tw = tiles[0].shape[:2]
    rows = math.ceil(len(tiles) / cols)
    width = cols * tw + (cols + 1) * GAP_PX
    height = HEADER_PX + rows * th + (rows + 1) * GAP_PX
    grid = np.full((height, width, 3), BACKGROUND, dtype=np.uint8)
    for k, tile in enumerate(tiles):
        y, x = tile_origin(k, cols, (th, tw))
        grid[y : y + th, x : x + tw] = tile
    _text(grid, title, (GAP_PX + 2, 18), INK, 0.5)
    return grid


def tile_origin(k: int, cols: int, tile_hw: tuple[int, int]) -> tuple[int, int]:
    """The (row, column) pixel of tile ``k``'s top-left corner in ``tile_grid``."""
    th, tw = tile_hw
    r, c = divmod(k, cols)
    return HEADER_PX + GAP_PX + r * (th + GAP_PX), GAP_PX + c * (tw + GAP_PX)


def choose_rows(anomalous: npt.ArrayLike, n: int, which: Which, seed: int) -> list[int]:
    """Up to ``n`` row positions drawn without replacement (seeded), in ascending order."""
    anomalous = np.asarray(anomalous, dtype=bool)
    rng = np.random.default_rng(seed)
    bad, good = np.flatnonzero(anomalous), np.flatnonzero(~anomalous)
    if which is Which.MIXED:  # half anomalous, the rest normal, each topping up the other
        n_bad = min(len(bad), max(n // 2, n - len(good)))
        counts = [(bad, n_bad), (good, min(len(good), n - n_bad))]
    else:
        pool = {Which.ANY: np.arange(len(anomalous)), Which.ANOMALOUS: bad,
                Which.NORMAL: good}[which]
        counts = [(pool, min(n, len(pool)))]
    picked: list[int] = []
    for pool, take in counts:
        picked.extend(int(i) for i in rng.choice(pool, size=take, replace=False))
    return sorted(picked)


# Each format's own flags: OpenCV warns on stderr of a flag the format does not take (a
# PNG compression level passed to a JPEG write).
_WRITE_FLAGS = {".png": [cv2.IMWRITE_PNG_COMPRESSION, 9], ".jpg": [cv2.IMWRITE_JPEG_QUALITY, 95],
                ".jpeg": [cv2.IMWRITE_JPEG_QUALITY, 95]}


def write_png(path: Path, rgb: U8) -> None:
    """Write an RGB array as a PNG (or JPEG, by the suffix); UsageError for other suffixes."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _WRITE_FLAGS:
        raise UsageError(f"{path}: write pictures as .png (or .jpg)")
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), _WRITE_FLAGS[suffix]):
        raise UsageError(f"{path}: cannot be written; check the folder")


def scaled(rgb: U8, scale: float) -> U8:
    """The picture resized by ``scale`` (area averaging when shrinking)."""
    if scale == 1.0:
        return rgb
    if not 0.05 <= scale <= 4.0:
        raise UsageError(f"--scale {scale}: use a value between 0.05 and 4")
    h, w = rgb.shape[:2]
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    inter = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    return np.ascontiguousarray(cv2.resize(rgb, size, interpolation=inter))


# ---------------------------------------------------------------- the dataset edge


def load_datapoint(dataset: Path, group: Any, shard: str, row: int, *, flip: bool,
                   caption: str) -> Datapoint:
    """One sample of an open shard as a Datapoint (mirrored when ``flip``)."""
    n = int(group[names.ARR_STAMP].shape[0])
    if not 0 <= row < n:
        raise DatasetError(f"{layout.shard_path(dataset, shard)}: row {row} beyond its {n} "
                           "samples; the split file is stale: rerun `paad-data split`")
    image = frame_at(group[names.ARR_IMAGE][row], layout.shard_path(dataset, shard), row)
    xy = np.asarray(group[names.ARR_PATH_XY][row])
    lidar = np.asarray(group[names.ARR_LIDAR][row])
    label = np.asarray(group[names.ARR_LABEL][row])
    if flip:
        image, _, xy, lidar = mirror_sample_arrays(image, xy, lidar, shard_camera(group))
    return Datapoint(image, xy, lidar, label, caption)


def caption_of(shard: str, row: int, *, stamp_ns: int, start_ns: int, first_failure: int,
               flip: bool) -> str:
    name = shard if len(shard) <= 26 else shard[:23] + "..."
    text = f"{name} #{row} t={(stamp_ns - start_ns) / 1e9:.1f}s"
    if first_failure >= 0:
        text += f" fail@{first_failure}"
    return text + (" mirrored" if flip else "")


def preview_dataset(
    dataset: Path,
    out: Path,
    *,
    split_file: Path | None = None,
    n: int = 16,
    which: Which = Which.ANY,
    seed: int = 0,
    cols: int | None = None,
    scale: float = 1.0,
) -> PreviewResult:
    """Draw ``n`` datapoints of ``dataset`` (or of one split file) as a grid PNG at ``out``."""
    if n < 1:
        raise UsageError(f"--n {n}: draw at least one datapoint")
    table = rows_table(Path(dataset), split_file)
    anomalous = table[names.COL_ANOMALOUS].to_numpy(zero_copy_only=False).astype(bool)
    picked = choose_rows(anomalous, n, which, seed)
    where = split_file or dataset
    if not picked:
        raise UsageError(f"{where}: no {which.value if which != Which.ANY else ''} datapoint "
                         "to draw".replace("  ", " "))
    cols_ = cols or max(1, min(len(picked), math.ceil(math.sqrt(len(picked)))))
    groups: dict[str, Any] = {}
    tiles, rows = [], []
    camera = CameraConfig()
    for k in picked:
        shard = str(table[names.COL_SHARD][k].as_py())
        row = int(table[names.COL_ROW][k].as_py())
        flip = bool(table[names.COL_FLIP][k].as_py())
        if shard not in groups:
            groups[shard] = layout.open_shard(Path(dataset), shard)
        caption = caption_of(shard, row, stamp_ns=int(table[names.COL_STAMP][k].as_py()),
                             start_ns=int(table[names.COL_RECORDING_START][k].as_py()),
                             first_failure=int(table[names.COL_FIRST_FAILURE][k].as_py()),
                             flip=flip)
        camera = shard_camera(groups[shard])
        tiles.append(datapoint_tile(
            load_datapoint(Path(dataset), groups[shard], shard, row, flip=flip, caption=caption),
            camera))
        rows.append((shard, row, flip))
    n_anom = int(anomalous[picked].sum())
    title = (f"{Path(where).name}: {len(picked)} of {len(anomalous)} datapoints "
             f"({n_anom} anomalous), seed {seed}")
    picture = scaled(tile_grid(tiles, cols_, title), scale)
    write_png(out, picture)
    return PreviewResult(Path(out), (picture.shape[1], picture.shape[0]), rows)
