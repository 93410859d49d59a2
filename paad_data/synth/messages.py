"""The four TerraSentia topics as rosbags messages, for ROS1 and ROS2 typestores.

A synthetic message is first a format-free :class:`Outgoing` (stamp, receive time and the
payload as arrays); :func:`to_msg` turns it into the typestore's message class, so every
format carries the very same content.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from paad_data.config import TopicsConfig
from paad_data.resources import packaged_msg_definitions
from paad_data.synth import lidar

CAMERA: Final = "camera"
LIDAR: Final = "lidar"
PLAN: Final = "plan"
MODE: Final = "mode"
ROLES: Final = (CAMERA, LIDAR, PLAN, MODE)

_TOPICS = TopicsConfig()
TOPICS: Final = {
    CAMERA: _TOPICS.camera.topic,
    LIDAR: _TOPICS.lidar.topic,
    PLAN: _TOPICS.plan.topic,
    MODE: _TOPICS.mode.topic,
}
MSGTYPES: Final = {
    CAMERA: "sensor_msgs/msg/CompressedImage",
    LIDAR: "sensor_msgs/msg/LaserScan",
    PLAN: "geometry_msgs/msg/PoseArray",
    MODE: "fpn_msgs/msg/Terrabot",
}
RATES_HZ: Final = {CAMERA: 30.0, LIDAR: 40.0, PLAN: 10.0, MODE: 10.0}
FRAME_IDS: Final = {CAMERA: "usb_cam", LIDAR: "laser", PLAN: "base_link", MODE: "base_link"}
CALLERIDS: Final = {
    CAMERA: "/terrasentia/usb_cam_node",
    LIDAR: "/terrasentia/urg_node",
    PLAN: "/terrasentia/mpc_node",
    MODE: "/terrasentia/nav_node",
}
TERRABOT: Final = MSGTYPES[MODE]


@dataclass(frozen=True)
class Outgoing:
    """One message before any format: ``payload`` is JPEG bytes (uint8), ranges (float32),
    plan poses ``(19, 3)`` as x, y, yaw, or the drive mode (int)."""

    role: str
    seq: int
    stamp_ns: int
    log_ns: int
    payload: Any


@functools.cache
def typestore(ros_version: int) -> Typestore:
    """A ROS1 (noetic) or ROS2 (humble) typestore with fpn_msgs/msg/Terrabot registered."""
    store = get_typestore(Stores.ROS1_NOETIC if ros_version == 1 else Stores.ROS2_HUMBLE)
    text = packaged_msg_definitions()[TERRABOT]
    store.register(get_types_from_msg(text, TERRABOT))
    return store


def to_msg(store: Typestore, ros_version: int, out: Outgoing) -> Any:
    """The typestore message of ``out`` (ROS1 headers carry ``seq``; ROS2 have none)."""
    types = store.types
    sec, nsec = divmod(out.stamp_ns, 1_000_000_000)
    stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    header_cls = types["std_msgs/msg/Header"]
    frame = FRAME_IDS[out.role]
    if ros_version == 1:
        header = header_cls(seq=out.seq, stamp=stamp, frame_id=frame)
    else:
        header = header_cls(stamp=stamp, frame_id=frame)
    cls = types[MSGTYPES[out.role]]
    if out.role == CAMERA:
        return cls(header=header, format="jpeg", data=out.payload)
    if out.role == LIDAR:
        return cls(
            header=header, angle_min=lidar.ANGLE_MIN, angle_max=lidar.ANGLE_MAX,
            angle_increment=lidar.ANGLE_INC, time_increment=1.0 / 40.0 / 1440.0,
            scan_time=1.0 / 40.0, range_min=lidar.RANGE_MIN_M, range_max=lidar.RANGE_MAX_M,
            ranges=out.payload, intensities=np.zeros(0, dtype=np.float32),
        )
    if out.role == PLAN:
        return cls(header=header, poses=_poses(types, out.payload))
    return cls(header=header, datalog_switch=1, drive_mode=int(out.payload),
               robot_controller_selection=0)


def _poses(types: Any, plan: npt.NDArray[np.float64]) -> list[Any]:
    pose_cls = types["geometry_msgs/msg/Pose"]
    point_cls = types["geometry_msgs/msg/Point"]
    quat_cls = types["geometry_msgs/msg/Quaternion"]
    poses = []
    for x, y, yaw in plan.tolist():
        half = yaw / 2.0
        poses.append(pose_cls(
            position=point_cls(x=x, y=y, z=0.0),
            orientation=quat_cls(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)),
        ))
    return poses
