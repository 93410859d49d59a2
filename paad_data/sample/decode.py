"""Message to array: camera frames, LiDAR ranges, plan points, drive mode, intrinsics;
and ``RawReader``, which reads what extraction needs from raw messages' bytes.

Each function returns None for a damaged message (the caller skips and counts it) and
raises only for problems of the whole topic (a field path the type does not have).
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data.config import CameraConfig
from paad_data.errors import TopicError
from paad_data.recording import header_stamp_ns
from paad_data.recording.base import RawMessage, Recording
from paad_data.recording.raw import (
    RawScan,
    raw_header_stamp_ns,
    read_compressed_image,
    read_pose_array_xy,
    read_scan,
)
from paad_data.store.frames import cv2_frame_flags

log = logging.getLogger(__name__)
U8 = npt.NDArray[np.uint8]
F32 = npt.NDArray[np.float32]
# Raw sensor_msgs/Image encodings read (as cv_bridge converts them to rgb8): bytes per
# pixel. 16-bit grey is scaled by 1/256 (rounded), as cv_bridge's conversion to 8 bits.
RAW_ENCODINGS: dict[str, int] = {
    "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8UC1": 1, "mono16": 2,
    "16UC1": 2, "bayer_rggb8": 1, "bayer_bggr8": 1, "bayer_gbrg8": 1, "bayer_grbg8": 1,
    "yuv422": 2, "uyvy": 2, "yuv422_yuy2": 2, "yuyv": 2,
}


def decode_image(msg: Any, width: int, height: int) -> U8 | None:
    """An RGB ``(height, width, 3)`` frame from a CompressedImage (JPEG/PNG) or a raw
    Image (an encoding of ``RAW_ENCODINGS``), resized with INTER_AREA if needed; None if
    undecodable."""
    encoding = getattr(msg, "encoding", None)
    if encoding is None:  # CompressedImage
        return decode_compressed(msg.data, width, height)
    rgb = _raw_to_rgb(msg, str(encoding))
    if rgb is None:
        return None
    return _sized(rgb, width, height)


def decode_compressed(data: Any, width: int, height: int) -> U8 | None:
    """An RGB ``(height, width, 3)`` frame from JPEG or PNG bytes; None if undecodable."""
    import cv2

    buf = np.frombuffer(data, dtype=np.uint8)
    bgr: Any = cv2.imdecode(buf, cv2_frame_flags()) if buf.size else None
    if bgr is None:
        return None
    return _sized(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), width, height)


def _sized(rgb: Any, width: int, height: int) -> U8:
    import cv2

    if rgb.shape[:2] != (height, width):
        rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb)


def _raw_to_rgb(msg: Any, encoding: str) -> U8 | None:
    size = RAW_ENCODINGS.get(encoding)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if size is None or h == 0 or w == 0 or step < w * size or data.size < h * step:
        return None
    pixels = data[: h * step].reshape(h, step)[:, : w * size].reshape(h, w, size)
    if encoding in ("mono16", "16UC1"):
        order = ">" if int(getattr(msg, "is_bigendian", 0) or 0) else "<"
        wide = np.ascontiguousarray(pixels).view(f"{order}u2")[:, :, 0]
        pixels = np.clip(np.rint(wide / 256.0), 0, 255).astype(np.uint8)[:, :, None]
    rgb = _converted(pixels, encoding)
    return None if rgb is None else np.ascontiguousarray(rgb)


def _converted(pixels: U8, encoding: str) -> U8 | None:
    """``pixels`` (h, w, bytes per pixel; 16-bit grey already 8-bit) as RGB; None where
    cv2's conversion refuses the frame's size (4:2:2 of odd width)."""
    import cv2

    if encoding in ("rgb8", "rgba8"):
        return pixels[:, :, :3]
    if encoding in ("bgr8", "bgra8"):
        return pixels[:, :, 2::-1]
    code = _CV2_CODES.get(encoding)
    if code is None:  # 8-bit grey
        return np.asarray(cv2.cvtColor(np.ascontiguousarray(pixels[:, :, 0]),
                                       cv2.COLOR_GRAY2RGB), dtype=np.uint8)
    if pixels.shape[2] == 2 and pixels.shape[1] % 2:  # 4:2:2: U and V per pixel pair
        return None
    source = np.ascontiguousarray(pixels if pixels.shape[2] == 2 else pixels[:, :, 0])
    try:
        return np.asarray(cv2.cvtColor(source, getattr(cv2, code)), dtype=np.uint8)
    except cv2.error:  # a size cv2's conversion refuses: an undecodable frame
        return None


# cv2's conversions to RGB of the Bayer and YUV 4:2:2 encodings (ROS's "yuv422" is UYVY).
_CV2_CODES = {
    "bayer_rggb8": "COLOR_BayerRGGB2RGB", "bayer_bggr8": "COLOR_BayerBGGR2RGB",
    "bayer_gbrg8": "COLOR_BayerGBRG2RGB", "bayer_grbg8": "COLOR_BayerGRBG2RGB",
    "yuv422": "COLOR_YUV2RGB_UYVY", "uyvy": "COLOR_YUV2RGB_UYVY",
    "yuv422_yuy2": "COLOR_YUV2RGB_YUY2", "yuyv": "COLOR_YUV2RGB_YUY2",
}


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
    damaged plan (fewer than 2 poses, or a position used that is not a finite float32)."""
    return points_from_xy(*pose_xy(msg, n_points), n_points)


def pose_xy(msg: Any, n_first: int) -> tuple[int, npt.NDArray[np.float64]]:
    """A PoseArray's or Path's pose count and the (x, y) of its first ``n_first`` poses."""
    poses = msg.poses
    xy = np.empty((min(len(poses), n_first), 2), dtype=np.float64)
    for i, pose in enumerate(poses[:n_first]):
        position = getattr(pose, "pose", pose).position  # nav_msgs/Path holds PoseStamped
        xy[i, 0] = float(position.x)
        xy[i, 1] = float(position.y)
    return len(poses), xy


def points_from_xy(count: int, xy: npt.NDArray[np.float64], n_points: int) -> F32 | None:
    """Plan points from a pose count and the first poses' (x, y); see ``plan_points``."""
    if count < 2:
        return None
    with np.errstate(over="ignore"):  # past float32's range is not finite once stored
        used = xy[:n_points].astype(np.float32)
    if not np.isfinite(used).all():
        return None
    out = np.full((n_points, 2), np.nan, dtype=np.float32)
    out[: len(used)] = used
    return out


def field_value(msg: Any, field_path: str, topic: str, source: object = None) -> Any:
    """The value at a dotted field path, e.g. ``drive_mode`` or ``status.mode``; the error
    for a missing field names the recording ``source`` where one is given."""
    value = msg
    for part in field_path.split("."):
        if not hasattr(value, part):
            fields = [f for f in getattr(value, "__dataclass_fields__", {}) if f != "__msgtype__"]
            where = f"{source}: " if source is not None else ""
            raise TopicError(
                f"{where}topic {topic}: its messages have no field {field_path!r} "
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


_IMAGE_T = "sensor_msgs/msg/CompressedImage"
_SCAN_T = "sensor_msgs/msg/LaserScan"
_POSES_T = "geometry_msgs/msg/PoseArray"


class RawReader:
    """What each role needs of a raw message: read from its bytes where the type's layout
    is known, else decoded. The bytes path is trusted per topic only once it agreed with a
    full decode of the topic's first message; that decode also catches a wrong definition.

    ``read`` gives ``(stamp_ns, view)``, or None for damaged bytes (skipped, counted by
    the recording). Views: camera, a CompressedImage's data (memoryview) or the decoded
    message; lidar, a ``RawScan`` (checked, not read yet) or anything with ``ranges`` and
    ``range_max``; plan, ``(pose count, first poses' xy)``; mode, the decoded message.
    """

    def __init__(self, rec: Recording, n_path_points: int) -> None:
        self._rec = rec
        self._n = n_path_points
        self._fast: dict[str, Callable[[RawMessage], tuple[int, Any] | None] | None] = {}

    def read(self, role: str, raw: RawMessage) -> tuple[int, Any] | None:
        fast = self._fast.get(raw.topic)
        if fast is not None:
            got = fast(raw)
            if got is not None:
                return got
        msg = self._rec.decode(raw)
        if msg is None:
            return None
        stamp_ns = raw_header_stamp_ns(raw)
        if stamp_ns is None:
            stamp_ns = header_stamp_ns(msg)
        first = raw.topic not in self._fast
        try:
            value = self._from_msg(role, _checked(role, msg) if first else msg)
        except AttributeError as err:  # a definition that is not the standard one
            raise self._wrong_fields(role, raw, str(err)) from err
        if first and role == "camera" and hasattr(msg, "encoding") \
                and str(msg.encoding) not in RAW_ENCODINGS:
            raise TopicError(
                f"{self._rec.info.path}: topic {raw.topic} (camera): raw Image encoding "
                f"{str(msg.encoding)!r} is not supported; supported: "
                f"{', '.join(RAW_ENCODINGS)} (or a CompressedImage topic)")
        if first:
            self._fast[raw.topic] = self._trust(role, raw, stamp_ns, value)
        return stamp_ns, value

    def _trust(self, role: str, raw: RawMessage, stamp_ns: int, value: Any
               ) -> Callable[[RawMessage], tuple[int, Any] | None] | None:
        """The topic's bytes reader, if it reads this message as the decode did."""
        fast = self._reader_for(role, raw.msgtype)
        got = None if fast is None else fast(raw)
        trusted = got is not None and got[0] == stamp_ns and _same(role, got[1], value)
        log.debug("%s: reading from the bytes: %s", raw.topic, trusted)
        return fast if trusted else None

    def _reader_for(self, role: str, msgtype: str
                    ) -> Callable[[RawMessage], tuple[int, Any] | None] | None:
        if role == "camera" and msgtype == _IMAGE_T:
            return read_compressed_image
        if role == "lidar" and msgtype == _SCAN_T:
            return read_scan
        if role == "plan" and msgtype == _POSES_T:
            n = self._n
            return lambda raw: read_pose_array_xy(raw, n)
        return None

    def _wrong_fields(self, role: str, raw: RawMessage, what: str) -> TopicError:
        return TopicError(
            f"{self._rec.info.path}: topic {raw.topic} ({role}): its {raw.msgtype or 'message'}"
            f" definition is not the standard one ({what}); fix the recording's definition "
            f"or set topics.{role}.topic in the config"
        )

    def _from_msg(self, role: str, msg: Any) -> Any:
        if role == "camera" and not hasattr(msg, "encoding"):
            return np.ascontiguousarray(msg.data, dtype=np.uint8).data
        if role == "plan":
            return pose_xy(msg, self._n)
        return msg


def beam_count(view: Any) -> int:
    """The number of ranges of a lidar view (see ``RawReader``)."""
    return view.n_ranges if type(view) is RawScan else len(view.ranges)


def scan_angles(view: Any) -> tuple[float, float]:
    """A lidar view's ``(angle_min, angle_increment)``."""
    if type(view) is RawScan:
        order = "<" if view.little else ">"  # angle_min, angle_max, angle_increment
        first, _, increment = struct.unpack_from(order + "fff", view.data, view.at)
        return float(first), float(increment)
    return float(view.angle_min), float(view.angle_increment)


def scan_of(view: Any) -> Any:
    """A lidar view with its ranges read (``ranges``, ``range_max``)."""
    return view.view() if type(view) is RawScan else view


_ROLE_FIELDS = {"camera": ("data",), "lidar": ("ranges", "range_max"), "plan": ("poses",)}


def _checked(role: str, msg: Any) -> Any:
    """``msg``, once it has every field the role reads (AttributeError naming one if not)."""
    need = _ROLE_FIELDS.get(role, ())
    if role == "camera" and hasattr(msg, "encoding"):  # a raw Image
        need += ("height", "width", "step")
    for name in need:
        if not hasattr(msg, name):
            raise AttributeError(f"no field {name!r}")
    return msg


def _same(role: str, fast: Any, value: Any) -> bool:
    """Whether a bytes-path view equals the decoded one (a layout check)."""
    if role == "camera":
        return bytes(fast) == bytes(value)
    if role == "lidar":
        fast = scan_of(fast)
        return bool(np.array_equal(np.asarray(fast.ranges, np.float32),
                                   np.asarray(value.ranges, np.float32), equal_nan=True)
                    and float(fast.range_max) == float(value.range_max))
    return bool(fast[0] == value[0] and np.array_equal(fast[1], value[1], equal_nan=True))
