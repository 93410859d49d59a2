"""Message to array: camera frames, LiDAR ranges, plan points, drive mode, intrinsics.

Each function returns None for a damaged message (the caller skips and counts it) and
raises only for problems of the whole topic (a field path the type does not have).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data.config import CameraConfig
from paad_data.errors import TopicError

U8 = npt.NDArray[np.uint8]
F32 = npt.NDArray[np.float32]
_RAW_ENCODINGS = {"rgb8": 3, "bgr8": 3, "mono8": 1}


def decode_image(msg: Any, width: int, height: int) -> U8 | None:
    """An RGB ``(height, width, 3)`` frame from a CompressedImage (JPEG/PNG) or a raw
    Image (rgb8, bgr8, mono8), resized with INTER_AREA if needed; None if undecodable."""
    import cv2

    encoding = getattr(msg, "encoding", None)
    rgb: Any
    if encoding is None:  # CompressedImage
        data = np.frombuffer(msg.data, dtype=np.uint8)
        bgr: Any = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if bgr is None:
            return None
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    else:
        rgb = _raw_to_rgb(msg, str(encoding))
        if rgb is None:
            return None
    if rgb.shape[:2] != (height, width):
        rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb)


def _raw_to_rgb(msg: Any, encoding: str) -> U8 | None:
    import cv2

    channels = _RAW_ENCODINGS.get(encoding)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if channels is None or h == 0 or w == 0 or step < w * channels or data.size < h * step:
        return None
    pixels = data[: h * step].reshape(h, step)[:, : w * channels].reshape(h, w, channels)
    if encoding == "rgb8":
        return np.ascontiguousarray(pixels)
    if encoding == "bgr8":
        return np.ascontiguousarray(pixels[:, :, ::-1])
    return np.ascontiguousarray(cv2.cvtColor(pixels, cv2.COLOR_GRAY2RGB))


def lidar_ranges(msg: Any, n_beams: int, resample: bool) -> tuple[F32 | None, bool]:
    """``(ranges, resampled)``: float32 ranges with non-finite values set to range_max.

    A scan with another beam count gives None, or is resampled over its field of view
    when ``resample`` is set.
    """
    ranges = np.asarray(msg.ranges, dtype=np.float32)
    resampled = False
    if ranges.shape != (n_beams,):
        if not resample or ranges.size < 2:
            return None, False
        src = np.linspace(0.0, 1.0, ranges.size)
        dst = np.linspace(0.0, 1.0, n_beams)
        finite = np.isfinite(ranges)
        if not finite.any():
            ranges = np.full(n_beams, np.inf, dtype=np.float32)
        else:
            ranges = np.interp(dst, src[finite], ranges[finite]).astype(np.float32)
        resampled = True
    range_max = np.float32(msg.range_max)
    return np.where(np.isfinite(ranges), ranges, range_max).astype(np.float32), resampled


def plan_points(msg: Any, n_points: int) -> F32 | None:
    """The plan's first ``n_points`` (x, y) as float32, NaN rows past its end; None for a
    damaged plan (fewer than 2 poses, or NaN in the poses used)."""
    poses = msg.poses
    if len(poses) < 2:
        return None
    out = np.full((n_points, 2), np.nan, dtype=np.float32)
    for i, pose in enumerate(poses[:n_points]):
        position = getattr(pose, "pose", pose).position  # nav_msgs/Path holds PoseStamped
        x, y = float(position.x), float(position.y)
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        out[i, 0] = x
        out[i, 1] = y
    return out


def field_value(msg: Any, field_path: str, topic: str) -> Any:
    """The value at a dotted field path, e.g. ``drive_mode`` or ``status.mode``."""
    value = msg
    for part in field_path.split("."):
        if not hasattr(value, part):
            fields = [f for f in getattr(value, "__dataclass_fields__", {}) if f != "__msgtype__"]
            raise TopicError(
                f"topic {topic}: its messages have no field {field_path!r} "
                f"(fields: {', '.join(fields) or 'none'}); set topics.mode.field in the config"
            )
        value = getattr(value, part)
    return value


def camera_from_info(msg: Any, camera: CameraConfig) -> CameraConfig:
    """The projection camera with the focal length and centre of a CameraInfo's K, scaled
    from the calibrated image size to the sample image size."""
    from dataclasses import replace

    k = [float(v) for v in np.asarray(msg.k if hasattr(msg, "k") else msg.K).reshape(-1)]
    width, height = int(msg.width), int(msg.height)
    sx = camera.width_px / width if width else 1.0
    sy = camera.height_px / height if height else 1.0
    return replace(camera, focal_px=k[0] * sx, cx_px=k[2] * sx, cy_px=k[5] * sy)
