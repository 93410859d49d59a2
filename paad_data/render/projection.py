"""Perspective projection of the MPC plan onto the front camera (REFERENCE.md).

For a path point x metres ahead and y metres to the left, with focal length f, camera
height h and image centre (cx, cy)::

    u = cx - f * y / x        v = cy + f * h / x

Points at or behind ``min_x_m`` have no image and are dropped (never mirrored with |x|).
The points are joined by a white line ``line_px`` wide on black, and the image is cropped
to the rows ``crop_top .. height_px - 1``.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from paad_data.config import CameraConfig

_U8 = npt.NDArray[np.uint8]
_F32 = npt.NDArray[np.float32]
_LIMIT_PX = 1 << 14  # far off-image vertices are clamped: the maths stays finite
_COORDS = np.arange(4096, dtype=np.float64)  # pixel-centre coordinates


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
    """The cropped path image ``(height_px - crop_top, width_px)`` uint8, 255 on the path.

    A pixel is on the path when its centre lies within ``line_px / 2`` of the polyline
    (round caps and joints). Unlike cv2's thick lines this rule is exactly symmetric, so
    a path with y negated renders as the mirror image (about column ``cx_px``).
    """
    height = camera.height_px - camera.crop_top
    out = np.zeros((height, camera.width_px), dtype=np.uint8)
    uv = project_path(path_xy, camera)
    if not len(uv):
        return out
    uv = np.clip(uv, -_LIMIT_PX, _LIMIT_PX)
    uv[:, 1] -= camera.crop_top
    radius = camera.line_px / 2.0
    segments = np.concatenate([uv[:-1], uv[1:]], axis=1) if len(uv) > 1 else np.tile(uv, 2)
    r2 = radius * radius
    width = camera.width_px
    for u0, v0, u1, v1 in segments.tolist():
        c0 = max(math.floor(min(u0, u1) - radius), 0)
        c1 = min(math.ceil(max(u0, u1) + radius), width - 1)
        r0 = max(math.floor(min(v0, v1) - radius), 0)
        r1 = min(math.ceil(max(v0, v1) + radius), height - 1)
        if c0 > c1 or r0 > r1:
            continue
        du, dv = u1 - u0, v1 - v0
        length2 = du * du + dv * dv
        cols = _COORDS[c0 : c1 + 1] - u0
        rows = _COORDS[r0 : r1 + 1, None] - v0
        if length2 > 0:
            t = (cols * (du / length2) + rows * (dv / length2)).clip(0.0, 1.0)
            dist2 = (cols - t * du) ** 2 + (rows - t * dv) ** 2
        else:
            dist2 = cols * cols + rows * rows
        out[r0 : r1 + 1, c0 : c1 + 1][dist2 <= r2] = 255
    return out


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
