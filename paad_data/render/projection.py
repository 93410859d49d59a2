"""Perspective projection of the MPC plan onto the front camera, drawn as the PAAD
reference draws it (REFERENCE.md).

For a path point x metres ahead and y metres to the left, with focal length f, camera
height h and image centre (cx, cy)::

    u = cx - f * y / x        v = cy + f * h / x

Points at or behind ``min_x_m`` have no image and are dropped (never mirrored with |x|,
as the reference's ``abs`` would). The remaining points are joined as the reference joins
them: Pillow's ``ImageDraw.line(points, fill=255, width=line_px, joint="curve")`` on a
black ``width_px x height_px`` ``L`` image, cropped to the rows ``crop_top ..
height_px - 1``. A single point draws nothing, as in Pillow. A mirrored datapoint's path
image is drawn anew from the negated plan (Pillow's wide line is not mirror-symmetric).
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

from paad_data.config import CameraConfig

_U8 = npt.NDArray[np.uint8]
_F32 = npt.NDArray[np.float32]
_LIMIT_PX = 1.0e5  # beyond this Pillow's rasteriser is not exact (see _drawable_runs)


def project_path(
    path_xy: npt.NDArray[np.floating], camera: CameraConfig = CameraConfig()
) -> npt.NDArray[np.float64]:
    """Pixel coordinates ``(K, 2)`` as ``(u, v)`` of the path points that lie ahead.

    ``path_xy`` is ``(N, 2)`` metres in the robot frame; NaN rows and points with
    ``x <= camera.min_x_m`` are dropped. Coordinates are in the full (uncropped) image.
    """
    pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    keep = np.isfinite(pts).all(axis=1) & (pts[:, 0] > camera.min_x_m)
    x = pts[keep, 0]
    y = pts[keep, 1]
    u = camera.cx_px - camera.focal_px * y / x
    v = camera.cy_px + camera.focal_px * camera.height_m / x
    return np.stack([u, v], axis=1)


def render_path_image(
    path_xy: npt.NDArray[np.floating], camera: CameraConfig = CameraConfig()
) -> npt.NDArray[np.uint8]:
    """The cropped path image ``(height_px - crop_top, width_px)`` uint8, 255 on the path,
    pixel for pixel Pillow's drawing of the projected points (see the module docstring)."""
    from PIL import Image, ImageDraw

    full = Image.new("L", (camera.width_px, camera.height_px), 0)
    uv = project_path(path_xy, camera)
    if len(uv) >= 2:
        draw = ImageDraw.Draw(full)
        for run in _drawable_runs(uv, camera):
            draw.line(run, fill=255, width=camera.line_px, joint="curve")
    cropped = full.crop((0, camera.crop_top, camera.width_px, camera.height_px))
    return np.array(cropped, dtype=np.uint8)


def _drawable_runs(uv: npt.NDArray[np.float64], camera: CameraConfig
                   ) -> list[list[tuple[float, float]]]:
    """The polyline as Pillow takes it: one run of ``(u, v)`` floats, exactly the projected
    points, while every coordinate is within ``_LIMIT_PX``. Pillow's integer rasteriser
    overflows far beyond that (a point just ahead of ``min_x_m``): such segments are cut
    to a box a line width around the image, which leaves every visible pixel as it was."""
    points = [(float(u), float(v)) for u, v in uv]
    if np.abs(uv).max() <= _LIMIT_PX:
        return [points]
    margin = 4.0 * camera.line_px
    box = (-margin, -margin, camera.width_px + margin, camera.height_px + margin)
    runs: list[list[tuple[float, float]]] = []
    for p0, p1 in itertools.pairwise(points):
        inside = all(abs(c) <= _LIMIT_PX for c in (*p0, *p1))
        segment = (p0, p1) if inside else _clip_segment(p0, p1, box)
        if segment is None:
            continue
        if inside and runs and runs[-1][-1] == segment[0]:
            runs[-1].append(segment[1])
        else:
            runs.append([segment[0], segment[1]])
    return runs


def _clip_segment(p0: tuple[float, float], p1: tuple[float, float],
                  box: tuple[float, float, float, float]
                  ) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The part of the segment inside ``box`` (Liang-Barsky), or None."""
    (x0, y0), (x1, y1) = p0, p1
    dx, dy = x1 - x0, y1 - y0
    lo, hi = 0.0, 1.0
    for p, q in ((-dx, x0 - box[0]), (dx, box[2] - x0), (-dy, y0 - box[1]), (dy, box[3] - y0)):
        if p == 0:
            if q < 0:
                return None
            continue
        t = q / p
        if p < 0:
            lo = max(lo, t)
        else:
            hi = min(hi, t)
        if lo > hi:
            return None
    return (x0 + lo * dx, y0 + lo * dy), (x0 + hi * dx, y0 + hi * dy)


def mirror_sample_arrays(
    image: npt.NDArray[np.uint8],
    path_xy: npt.NDArray[np.floating],
    lidar: npt.NDArray[np.floating],
    camera: CameraConfig = CameraConfig(),
) -> tuple[_U8, _U8, _F32, _F32]:
    """The mirror image of one datapoint: image flipped left-right, path y negated and
    re-projected, LiDAR ranges reversed (the scan runs right to left).

    Returns ``(image, path_image, path_xy, lidar)``.
    """
    flipped_xy = np.asarray(path_xy, dtype=np.float32).copy()
    flipped_xy[..., 1] = -flipped_xy[..., 1]
    return (
        np.ascontiguousarray(image[:, ::-1]),
        render_path_image(flipped_xy, camera),
        flipped_xy,
        np.ascontiguousarray(np.asarray(lidar, dtype=np.float32)[::-1]),
    )
