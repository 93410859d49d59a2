"""The planned path in a bird's-eye view (the paper's BEV ablation), at the size of the
front-view path image so the same PathCNN reads it.

Robot at the bottom centre, x forward up the image, y left to the left; ``BEV_M_PER_PX``
metres per pixel (2 m ahead across the 128 rows, +-2.5 m across the 320 columns). The
points are joined by a white line ``line_px`` wide on black, as in the front view.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from paad_data import names

BEV_M_PER_PX = 2.0 / names.PATH_IMAGE_H
_SHIFT = 4  # cv2 fixed-point bits: sub-pixel vertices


def bev_pixels(path_xy: npt.NDArray[np.floating]) -> npt.NDArray[np.float64]:
    """Pixel coordinates ``(K, 2)`` as ``(col, row)`` of the finite path points."""
    pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    col = names.IMAGE_W / 2.0 - pts[:, 1] / BEV_M_PER_PX
    row = names.PATH_IMAGE_H - pts[:, 0] / BEV_M_PER_PX
    return np.stack([col, row], axis=1)


def render_bev_path_image(
    path_xy: npt.NDArray[np.floating], line_px: int = 6
) -> npt.NDArray[np.uint8]:
    """The BEV path image ``(128, 320)`` uint8, 255 on the path (robot at the bottom centre)."""
    out = np.zeros((names.PATH_IMAGE_H, names.IMAGE_W), dtype=np.uint8)
    pix = bev_pixels(path_xy)
    if not len(pix):
        return out
    # Far-away vertices are clamped, so cv2's fixed-point maths never overflows.
    fixed = np.round(np.clip(pix, -4096, 4096) * (1 << _SHIFT)).astype(np.int32)
    cv2.polylines(out, [fixed.reshape(-1, 1, 2)], isClosed=False, color=255,
                  thickness=line_px, lineType=cv2.LINE_8, shift=_SHIFT)
    return out
