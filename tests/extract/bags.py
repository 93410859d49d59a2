"""Small TerraSentia-like ROS1 bags written with rosbags' own writer, with known times.

Camera frame i is a uniform grey JPEG of level ``frame_level(i)``, so a test can tell
from a sample's pixels which frame was used.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Writer

from paad_data.synth.messages import typestore

S = 1_000_000_000
MS = 1_000_000
T0 = 1_650_000_000 * S  # 2022-04-15 UTC
CAMERA = "/terrasentia/usb_cam_node/rotated/compressed"
LIDAR = "/terrasentia/scan"
PLAN = "/terrasentia/mpc_node/mpc_pred_vals"
MODE = "/terrasentia/nav_mode"


def frame_level(i: int) -> int:
    return 16 + (i % 28) * 8


def level_to_frame(level: float) -> int:
    """The frame index modulo 28 of a decoded frame's mean level."""
    return round((level - 16) / 8) % 28


@dataclass
class BagSpec:
    duration_s: float = 12.0
    camera_hz: float = 30.0
    lidar_hz: float = 40.0
    plan_hz: float = 10.0
    mode_hz: float = 10.0
    camera_delay_ns: int = 30 * MS  # header stamp earlier than the receive time
    manual: list[tuple[float, float]] = field(default_factory=list)  # [from_s, to_s) manual
    camera_gaps: list[tuple[float, float]] = field(default_factory=list)
    bad_frames: set[int] = field(default_factory=set)  # frame indices with garbage bytes
    # frame indices whose JPEG is cut inside its data and closed with EOI: damaged, yet
    # libjpeg decodes it (grey below the cut) with a warning
    cut_frames: set[int] = field(default_factory=set)
    n_beams: int = 1081
    short_plan_at: set[int] = field(default_factory=set)
    topics: dict[str, str] = field(default_factory=dict)  # role -> topic name override
    image_size: tuple[int, int] = (320, 240)


def _header(store, stamp_ns: int):
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    return Header(seq=0, stamp=Time(sec=stamp_ns // S, nanosec=stamp_ns % S), frame_id="")


def plan_xy(time_ns: int) -> np.ndarray:
    """The plan published at ``time_ns``: 19 points 0.2 m apart with a slow sideways drift."""
    x = 0.2 * np.arange(1, 20)
    y = 0.05 * np.sin(time_ns / S) * x
    return np.stack([x, y], axis=1)


def cut_jpeg(jpeg: bytes) -> bytes:
    """``jpeg`` cut halfway through its entropy-coded data and closed with EOI: libjpeg
    decodes it with "Corrupt JPEG data: premature end of data segment"."""
    scan = jpeg.index(b"\xff\xda")
    return jpeg[: (scan + len(jpeg)) // 2] + b"\xff\xd9"


def write_bag(path: Path, spec: BagSpec | None = None) -> Path:
    spec = spec or BagSpec()
    store = typestore(1)
    t = store.types
    events = []  # (receive_ns, order, topic, msgtype, message)
    end = T0 + int(spec.duration_s * S)
    names = {"camera": CAMERA, "lidar": LIDAR, "plan": PLAN, "mode": MODE, **spec.topics}

    def times(hz: float, offset: int = 0):
        return range(T0 + offset, end, int(S / hz))

    for i, stamp in enumerate(times(spec.camera_hz, 5 * MS)):
        rel = (stamp - T0) / S
        if any(a <= rel < b for a, b in spec.camera_gaps):
            continue
        w, h = spec.image_size
        img = np.full((h, w, 3), frame_level(i), dtype=np.uint8)
        _, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
        data = np.frombuffer(b"garbage!" * 20, np.uint8) if i in spec.bad_frames else buf
        if i in spec.cut_frames:
            data = np.frombuffer(cut_jpeg(buf.tobytes()), np.uint8)
        msg = t["sensor_msgs/msg/CompressedImage"](
            header=_header(store, stamp), format="jpeg", data=np.asarray(data, np.uint8)
        )
        events.append((stamp + spec.camera_delay_ns, 0, names["camera"],
                       "sensor_msgs/msg/CompressedImage", msg))
    for stamp in times(spec.lidar_hz, 2 * MS):
        ranges = np.linspace(0.5, 3.0, spec.n_beams).astype(np.float32)
        ranges[::100] = np.inf
        msg = t["sensor_msgs/msg/LaserScan"](
            header=_header(store, stamp), angle_min=-2.356, angle_max=2.356,
            angle_increment=0.00436, time_increment=0.0, scan_time=0.025, range_min=0.02,
            range_max=10.0, ranges=ranges, intensities=np.zeros(0, np.float32),
        )
        events.append((stamp + 3 * MS, 1, names["lidar"], "sensor_msgs/msg/LaserScan", msg))
    Pose, Point, Quat = t["geometry_msgs/msg/Pose"], t["geometry_msgs/msg/Point"], \
        t["geometry_msgs/msg/Quaternion"]
    for i, stamp in enumerate(times(spec.plan_hz, 7 * MS)):
        xy = plan_xy(stamp)[: 1 if i in spec.short_plan_at else 19]
        poses = [Pose(position=Point(x=float(x), y=float(y), z=0.0),
                      orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)) for x, y in xy]
        msg = t["geometry_msgs/msg/PoseArray"](header=_header(store, stamp), poses=poses)
        events.append((stamp + 4 * MS, 2, names["plan"], "geometry_msgs/msg/PoseArray", msg))
    for stamp in times(spec.mode_hz, 1 * MS):
        rel = (stamp - T0) / S
        manual = any(a <= rel < b for a, b in spec.manual)
        msg = t["fpn_msgs/msg/Terrabot"](header=_header(store, stamp), datalog_switch=0,
                                          drive_mode=1 if manual else 2,
                                          robot_controller_selection=0)
        events.append((stamp + 1 * MS, 3, names["mode"], "fpn_msgs/msg/Terrabot", msg))
    events.sort(key=lambda e: (e[0], e[1]))
    with Writer(path) as writer:
        conns = {}
        for receive, _, topic, msgtype, msg in events:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], receive, store.serialize_ros1(msg, msgtype))
    return path
