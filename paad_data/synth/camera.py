"""The front camera: the field drawn from the robot's pose with the pinhole of REFERENCE.md.

A world point is seen from the camera (``CAMERA_AHEAD_M`` ahead of the robot's reference
point, ``CameraConfig.height_m`` above the ground, looking along the robot's heading) at
``u = cx - f * left / ahead`` and ``v = cy - f * up / ahead``: the same projection as the
path image, so the plan drawn on the image lands on the ground the robot will drive over.
Strokes are drawn far to near with cv2 in a few calls per frame (grouped by line width and
shade); the projections of a block of frames are computed together in numpy, and the soil
and canopy textures are drawn once per recording.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
import numpy.typing as npt

from paad_data.config import CameraConfig
from paad_data.synth.robot import Occlusion
from paad_data.synth.world import N_ROWS_EACH_SIDE, DayStyle, Field

U8 = npt.NDArray[np.uint8]
F64 = npt.NDArray[np.float64]

CAMERA_AHEAD_M = 0.25
NEAR_M = 0.12  # strokes with a point closer than this (or behind) are not drawn
WINDOW_M = (-0.4, 7.5)  # strokes drawn individually; farther rows are foliage walls
_WIDTH_BUCKETS = np.array([1, 2, 3, 5, 8, 12, 18, 27, 40])
_N_SHADES = 4  # stem, leaf, dark leaf, weed
_N_NOISE = 8
_NOISE_OFFSET = 12
# One cv2.polylines call: colour, line width, the polylines. They are one array (m, points,
# 2), which cv2 takes as the sequence of its m rows, as it takes a list of them (without a
# Python object per polyline).
_Group = tuple[tuple[int, int, int], int, Sequence[npt.NDArray[np.int32]]]


class CameraRenderer:
    """Renders and JPEG-encodes frames of one recording's field."""

    def __init__(
        self, field: Field, style: DayStyle, rng: np.random.Generator, quality: int = 85,
        camera: CameraConfig = CameraConfig(), *, draft: bool = False,
    ) -> None:
        self._field = field
        self._draft = draft
        self._cam = camera
        self._quality = [int(cv2.IMWRITE_JPEG_QUALITY), quality]
        # Colours sit a little dark: the per-frame noise adds _NOISE_OFFSET on average.
        self._palette = [_darker(c, _NOISE_OFFSET) for c in _palette(style)]
        # Thin strokes are far ones: fade their colour towards the far foliage.
        self._colours = [
            _mix(self._palette[sh], self._palette[5], max(0.0, 0.7 - 0.12 * b))
            for b in range(len(_WIDTH_BUCKETS)) for sh in range(_N_SHADES)
        ]
        self._base = _background(style, camera, rng)
        self._wall_corners = _wall_corners(field)
        self._strokes = _Drawable.of(field, camera, draft)
        # Sensor noise, added per frame from a small bank; its mean is taken off the base.
        noise = rng.normal(0.0, 7.0, (_N_NOISE, camera.height_px, camera.width_px, 1))
        noise = np.repeat(noise, 3, axis=3) + rng.normal(0.0, 2.0, (*noise.shape[:3], 3))
        self._noise = np.clip(noise + _NOISE_OFFSET, 0, 255).astype(np.uint8)
        offset = np.full_like(self._base, _NOISE_OFFSET)
        self._base = np.asarray(cv2.subtract(self._base, offset), dtype=np.uint8)

    def render(
        self, x_m: float, y_m: float, psi_rad: float, frame: int,
        occlusions: Sequence[tuple[Occlusion, float]] = (),
    ) -> U8:
        """The BGR frame (H, W, 3) seen from robot pose (x, y, heading)."""
        return self.render_many(np.array([[x_m, y_m, psi_rad]]), [frame], [occlusions])[0]

    def render_many(
        self, poses: F64, frames: Sequence[int],
        occlusions: Sequence[Sequence[tuple[Occlusion, float]]] = (),
    ) -> list[U8]:
        """The frames seen from ``poses`` (n, 3: x, y, heading), ``frames`` their indices
        (they pick the sensor noise), ``occlusions`` one list per frame (or none).

        The projections of every frame are computed together; each frame then costs its
        cv2 drawing calls only. A frame equals what ``render`` gives for its pose.
        """
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        psi = poses[:, 2]
        cos = np.array([math.cos(p) for p in psi.tolist()])
        sin = np.array([math.sin(p) for p in psi.tolist()])
        cx = poses[:, 0] + CAMERA_AHEAD_M * cos
        cy = poses[:, 1] + CAMERA_AHEAD_M * sin
        views = _Views(cx, cy, cos, sin)
        walls = self._wall_polygons(views)
        strokes = self._stroke_groups(views)
        out = []
        for k, frame in enumerate(frames):
            img = self._base.copy()
            for poly in walls[k]:
                cv2.fillConvexPoly(img, poly, self._palette[5])
            for colour, width, lines in strokes[k]:
                cv2.polylines(img, lines, False, colour, width, cv2.LINE_8)
            for occ, progress in occlusions[k] if k < len(occlusions) else ():
                if occ.kind in ("camera", "both"):
                    _lens_leaf(img, occ, progress, self._palette[4])
            if not self._draft:
                cv2.add(img, self._noise[frame % _N_NOISE], dst=img)
            out.append(img)
        return out

    def encode(self, img: U8) -> U8:
        """JPEG bytes of a frame, as a uint8 array."""
        ok, buf = cv2.imencode(".jpg", img, self._quality)
        if not ok:  # pragma: no cover - cv2 only fails on empty images
            raise RuntimeError("cv2.imencode failed on a synthetic frame")
        return np.asarray(buf, dtype=np.uint8).reshape(-1)

    def _project(self, pts: F64, views: _Views, which: npt.NDArray[np.intp]
                 ) -> tuple[F64, F64, F64]:
        """Camera-frame depth and pixel (u, v) of world points ``pts`` (m, p, 3), point
        set ``i`` seen from view ``which[i]``."""
        c, s = views.cos[which, None], views.sin[which, None]
        dx = pts[..., 0] - views.cx[which, None]
        dy = pts[..., 1] - views.cy[which, None]
        ahead = c * dx + s * dy
        left = -s * dx + c * dy
        up = pts[..., 2] - self._cam.height_m
        safe = np.maximum(ahead, 1e-3)
        f = self._cam.focal_px
        u = self._cam.cx_px - f * left / safe
        v = self._cam.cy_px - f * up / safe
        return ahead, _clip_px(u), _clip_px(v)

    def _wall_polygons(self, views: _Views) -> list[list[npt.NDArray[np.int32]]]:
        """Per view: far rows (and near rows beyond the stroke window) as foliage walls."""
        n, n_walls = len(views.cx), len(self._wall_corners)
        which = np.repeat(np.arange(n), n_walls)
        corners = np.tile(self._wall_corners, (n, 1, 1))
        corners[..., 0] += views.cx[which, None]
        ahead, u, v = self._project(corners, views, which)
        poly = np.stack([u, v], axis=2).round().astype(np.int32).reshape(n, n_walls, 4, 2)
        shown = (ahead > NEAR_M).all(axis=1).reshape(n, n_walls)
        return [list(poly[k][shown[k]]) for k in range(n)]

    def _stroke_groups(self, views: _Views) -> list[list[_Group]]:
        """Per view: the plants as (colour, line width, polylines), far to near, one group
        per (line width, shade).

        The views of a block see nearly the same strokes, so the depth of every stroke of
        the block's windows is computed from every view at once (a dense (views, strokes,
        3) array, by broadcasting); the pixels are computed for the strokes seen only. The
        arithmetic of each value is that of ``_project``, so the pixels are the same.
        """
        st = self._strokes
        n = len(views.cx)
        lo = np.searchsorted(st.base_x, views.cx + WINDOW_M[0])
        hi = np.searchsorted(st.base_x, views.cx + WINDOW_M[1])
        a, b = int(lo.min()), int(hi.max())
        cx, cy = views.cx[:, None, None], views.cy[:, None, None]
        c, s = views.cos[:, None, None], views.sin[:, None, None]
        dx = st.x[None, a:b] - cx
        dy = st.y[None, a:b] - cy
        ahead = c * dx + s * dy
        depth = np.add.reduce(ahead, axis=2) / 3
        j = np.arange(a, b)
        seen = (ahead > NEAR_M).all(axis=2) & (depth <= st.view_m[a:b])
        seen &= (j >= lo[:, None]) & (j < hi[:, None])
        which, stroke = np.nonzero(seen)
        ahead, dx, dy, depth = ahead[seen], dx[seen], dy[seen], depth[seen]
        stroke += a
        left = -views.sin[which, None] * dx + views.cos[which, None] * dy
        safe = np.maximum(ahead, 1e-3)
        u = _clip_px(self._cam.cx_px - self._cam.focal_px * left / safe)
        v = _clip_px(self._cam.cy_px - st.f_up[stroke] / safe)
        width_px = st.f_width[stroke] / depth
        bucket = np.searchsorted(_WIDTH_BUCKETS, width_px).clip(0, len(_WIDTH_BUCKETS) - 1)
        n_keys = len(self._colours)
        key = which * n_keys + bucket * _N_SHADES + st.shade[stroke]
        order = np.argsort(key, kind="stable")
        pts = np.stack([u, v], axis=2).round().astype(np.int32)[order]
        # Stems are straight: base and top suffice (half the segments to draw).
        ends = np.ascontiguousarray(pts[:, ::2])
        sizes_k = np.bincount(key, minlength=n * n_keys)
        bounds = np.concatenate([[0], np.cumsum(sizes_k)]).tolist()
        out: list[list[_Group]] = [[] for _ in range(n)]
        for slot in np.flatnonzero(sizes_k).tolist():
            k, group = divmod(slot, n_keys)
            b, shade = divmod(group, _N_SHADES)
            lines = (ends if shade == 0 else pts)[bounds[slot] : bounds[slot + 1]]
            out[k].append((self._colours[group], int(_WIDTH_BUCKETS[b]),
                           cast("Sequence[npt.NDArray[np.int32]]", lines)))
        return out


@dataclass(frozen=True)
class _Drawable:
    """The strokes the camera can draw (``Field`` order, by base X), as it needs them: a
    stroke whose ``view_m`` is 0 is never drawn (its depth is above ``NEAR_M``), and the
    draft camera draws stems only. ``x``, ``y`` (K, 3) are the points' world X and Y;
    ``f_up`` the focal length times their height above the camera, ``f_width`` the focal
    length times the stroke's width (the products ``_project`` forms first)."""

    base_x: F64
    x: F64
    y: F64
    f_up: F64
    f_width: F64
    view_m: F64
    shade: npt.NDArray[np.int64]

    @staticmethod
    def of(field: Field, cam: CameraConfig, draft: bool) -> _Drawable:
        keep = field.view_m > 0
        if draft:
            keep &= field.shade == 0
        pts = field.points[keep]
        return _Drawable(
            base_x=field.base_x[keep],
            x=np.ascontiguousarray(pts[:, :, 0]),
            y=np.ascontiguousarray(pts[:, :, 1]),
            f_up=cam.focal_px * (pts[:, :, 2] - cam.height_m),
            f_width=cam.focal_px * field.width_m[keep],
            view_m=field.view_m[keep],
            shade=field.shade[keep],
        )


def _clip_px(a: F64) -> F64:
    """``a`` clipped to +-9000 pixels (np.clip's result, without its overhead on small
    arrays)."""
    return np.minimum(np.maximum(a, -9000), 9000)


@dataclass(frozen=True)
class _Views:
    """Camera positions ``cx``, ``cy`` (n,) in the world and the cosine and sine of each
    heading."""

    cx: F64
    cy: F64
    cos: F64
    sin: F64


def _wall_corners(field: Field) -> F64:
    """Corners (rows, 4, 3) of each row's foliage wall relative to the camera's X, far first."""
    n_near = 2 * N_ROWS_EACH_SIDE
    walls = []
    # Walls beyond the first far row lie wholly behind it in the image: not drawn.
    for i, row_y in enumerate(field.row_y[: n_near + 2].tolist()):
        start = WINDOW_M[1] - 0.3 if i < n_near else 1.0
        walls.append([[start, row_y, 0.0], [start + 45.0, row_y, 0.0],
                      [start + 45.0, row_y, 0.9], [start, row_y, 0.9]])
    corners = np.array(walls, dtype=np.float64)
    return corners[np.argsort(-np.abs(field.row_y[: n_near + 2]), kind="stable")]


def _darker(bgr: tuple[int, int, int], by: int) -> tuple[int, int, int]:
    return (max(bgr[0] - by, 0), max(bgr[1] - by, 0), max(bgr[2] - by, 0))


def _mix(a: tuple[int, int, int], b: tuple[int, int, int], t: float) -> tuple[int, int, int]:
    return (
        round(a[0] * (1 - t) + b[0] * t),
        round(a[1] * (1 - t) + b[1] * t),
        round(a[2] * (1 - t) + b[2] * t),
    )


def _lit(bgr: tuple[float, float, float], style: DayStyle) -> tuple[int, int, int]:
    """A colour under the day's light: scaled by brightness, tinted by warmth."""
    warm = style.warmth * 0.12
    b, g, r = bgr[0] * (1 - warm), bgr[1], bgr[2] * (1 + warm)
    return (
        int(np.clip(b * style.brightness, 0, 255)),
        int(np.clip(g * style.brightness, 0, 255)),
        int(np.clip(r * style.brightness, 0, 255)),
    )


def _palette(style: DayStyle) -> list[tuple[int, int, int]]:
    """Colours by shade index: 0 stem, 1-2 leaves, 3 weeds, 4 lens leaf, 5 far foliage."""
    lb, lg, lr = style.leaf_bgr
    return [
        _lit((lb * 0.8, lg * 0.85, lr * 1.1), style),
        _lit((lb, lg, lr), style),
        _lit((lb * 0.7, lg * 0.75, lr * 0.7), style),
        _lit((lb * 0.6, lg * 1.1, lr * 1.2), style),
        _lit((lb * 0.35, lg * 0.5, lr * 0.35), style),
        _lit((lb * 0.45, lg * 0.55, lr * 0.45), style),
    ]


def _background(style: DayStyle, cam: CameraConfig, rng: np.random.Generator) -> U8:
    """Canopy above the horizon, textured soil below it (drawn once per recording)."""
    h, w = cam.height_px, cam.width_px
    horizon = round(cam.cy_px)
    img = np.empty((h, w, 3), dtype=np.float64)
    lb, lg, lr = style.leaf_bgr
    top = np.linspace(0.35, 0.55, horizon)[:, None, None]
    img[:horizon] = top * np.array(_lit((lb, lg, lr), style), dtype=np.float64)
    rows = np.arange(h - horizon, dtype=np.float64)[:, None, None]
    near = 0.75 + 0.35 * rows / max(h - horizon - 1, 1)
    img[horizon:] = near * np.array(_lit(style.soil_bgr, style), dtype=np.float64)
    blobs = cv2.GaussianBlur(rng.normal(0.0, 1.0, (h, w)), (0, 0), 2.5)
    img *= (1.0 + 0.25 * blobs / max(float(blobs.std()), 1e-9))[:, :, None]
    return np.clip(img, 0, 255).astype(np.uint8)


def _lens_leaf(img: U8, occ: Occlusion, progress: float, colour: tuple[int, int, int]) -> None:
    """A blurred leaf over part of the lens: slides in from ``occ.side``, then out again."""
    h, w = img.shape[:2]
    cover = occ.coverage * math.sin(math.pi * min(max(progress, 0.0), 1.0))
    if cover <= 0.02:
        return
    # The leaf's inner edge reaches ``cover`` of the width in from the edge on its side.
    axis_x = round(w * 0.6)
    inner = w * cover if occ.side > 0 else w * (1.0 - cover)
    centre_x = round(inner - axis_x if occ.side > 0 else inner + axis_x)
    leaf = img.copy()
    cv2.ellipse(leaf, (centre_x, h // 2), (axis_x, round(h * 0.8)), 15 * occ.side, 0, 360,
                colour, -1)
    cv2.line(leaf, (centre_x, 0), (centre_x + round(occ.side * w * 0.1), h),
             tuple(min(255, c + 25) for c in colour), 4)
    cv2.GaussianBlur(leaf, (0, 0), 3.0, dst=leaf)
    img[:] = leaf
