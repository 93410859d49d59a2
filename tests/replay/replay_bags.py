"""A small TerraSentia-like ROS1 bag, written with rosbags' own writer, whose every
message time is known, so replay's steps, alarms and disengagements can be predicted.

Times (ms after T0, receive = stamp + latency): one LiDAR scan received at exactly T0 (so
the replay's steps fall at T0 + 100 k ms), then scans stamped 10 + 25 i (+3); camera frames
stamped 5 + 33.3 i (+30); plans stamped 7 + 100 i (+4); drive mode stamped 100 j (+1). No
message is received on a step time, so step k (at 100 k ms) sees the mode message k - 1.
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
T0 = 1_650_000_000 * S
CAMERA = "/terrasentia/usb_cam_node/rotated/compressed"
LIDAR = "/terrasentia/scan"
PLAN = "/terrasentia/mpc_node/mpc_pred_vals"
MODE = "/terrasentia/nav_mode"
N_BEAMS = 1081
ANGLE_MIN = -np.radians(135.0)
ANGLE_INC = np.radians(0.25)
FORWARD = slice(360, 721)  # the beams within +-45 deg: 361 of them
OPEN_M = 2.0


PARTIAL_BEAMS = 289  # of the 361 forward beams: 80 %, under the baseline's 85 %


@dataclass
class Spec:
    duration_s: float = 20.0
    manual: list[tuple[float, float]] = field(default_factory=list)  # [from, to) s, by stamp
    # LiDAR scans stamped in [from, to] s have this many forward beams (from the right) at
    # 0.2 m; the others see OPEN_M everywhere.
    blocked: list[tuple[float, float, int]] = field(default_factory=list)
    with_mode: bool = True


def _header(store, stamp_ns: int):
    t = store.types
    return t["std_msgs/msg/Header"](
        seq=0, stamp=t["builtin_interfaces/msg/Time"](sec=stamp_ns // S, nanosec=stamp_ns % S),
        frame_id="")


def _scan(store, stamp_ns: int, spec: Spec):
    ranges = np.full(N_BEAMS, OPEN_M, dtype=np.float32)
    rel = (stamp_ns - T0) / S
    for a, b, count in spec.blocked:
        if a <= rel <= b:
            ranges[FORWARD.start : FORWARD.start + count] = 0.2
    return store.types["sensor_msgs/msg/LaserScan"](
        header=_header(store, stamp_ns), angle_min=float(ANGLE_MIN), angle_max=-float(ANGLE_MIN),
        angle_increment=float(ANGLE_INC), time_increment=0.0, scan_time=0.025, range_min=0.02,
        range_max=10.0, ranges=ranges, intensities=np.zeros(0, np.float32))


def write_bag(path: Path, spec: Spec) -> Path:
    store = typestore(1)
    t = store.types
    end = T0 + round(spec.duration_s * S)
    events: list[tuple[int, str, str, object]] = []
    lidar_t = "sensor_msgs/msg/LaserScan"
    events.append((T0, LIDAR, lidar_t, _scan(store, T0 - 3 * MS, spec)))
    events += [(stamp + 3 * MS, LIDAR, lidar_t, _scan(store, stamp, spec))
               for stamp in range(T0 + 10 * MS, end, 25 * MS)]
    _, jpeg = cv2.imencode(".jpg", np.full((240, 320, 3), 90, np.uint8))
    for stamp in range(T0 + 5 * MS, end, S // 30):
        msg = t["sensor_msgs/msg/CompressedImage"](
            header=_header(store, stamp), format="jpeg", data=np.asarray(jpeg, np.uint8))
        events.append((stamp + 30 * MS, CAMERA, "sensor_msgs/msg/CompressedImage", msg))
    pose, point, quat = (t["geometry_msgs/msg/Pose"], t["geometry_msgs/msg/Point"],
                         t["geometry_msgs/msg/Quaternion"])
    poses = [pose(position=point(x=0.2 * (k + 1), y=0.0, z=0.0),
                  orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0)) for k in range(12)]
    for stamp in range(T0 + 7 * MS, end, 100 * MS):
        msg = t["geometry_msgs/msg/PoseArray"](header=_header(store, stamp), poses=poses)
        events.append((stamp + 4 * MS, PLAN, "geometry_msgs/msg/PoseArray", msg))
    if spec.with_mode:
        for stamp in range(T0, end, 100 * MS):
            rel = (stamp - T0) / S
            manual = any(a <= rel < b for a, b in spec.manual)
            msg = t["fpn_msgs/msg/Terrabot"](header=_header(store, stamp), datalog_switch=0,
                                              drive_mode=1 if manual else 2,
                                              robot_controller_selection=0)
            events.append((stamp + MS, MODE, "fpn_msgs/msg/Terrabot", msg))
    events.sort(key=lambda e: e[0])
    with Writer(path) as writer:
        conns = {}
        for receive, topic, msgtype, msg in events:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], receive, store.serialize_ros1(msg, msgtype))
    return path
