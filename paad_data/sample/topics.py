"""Which topic plays which role (camera, LiDAR, plan, drive mode), checked against types."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from paad_data import config as cfg
from paad_data.errors import EmptyRecordingError, TopicError
from paad_data.recording.base import DEFINITIONS_LOST, RecordingInfo

log = logging.getLogger(__name__)

ROLE_TYPES: dict[str, tuple[str, ...]] = {
    "camera": cfg.CAMERA_TYPES,
    "lidar": cfg.LIDAR_TYPES,
    "plan": cfg.PLAN_TYPES,
    "mode": cfg.MODE_TYPES,
}


@dataclass(frozen=True)
class RoleTopic:
    topic: str
    msgtype: str


def topic_table(info: RecordingInfo) -> str:
    """``name (type, count)`` for every topic, for error messages."""
    parts = [f"{t.name} ({t.msgtype}, {t.count})" for t in info.topics.values()]
    return ", ".join(parts) or "none"


def resolve_topic(
    path: Path, info: RecordingInfo, role: str, wanted: str, types: tuple[str, ...],
    *, mode_field_any_type: bool = False,
) -> RoleTopic:
    """The topic for ``role``: the configured one, or the only topic of an accepted type."""
    topic = info.topics.get(wanted)
    if topic is not None:
        if topic.msgtype not in types and not mode_field_any_type:
            raise TopicError(
                f"{path}: topic {wanted} ({role}) has type {topic.msgtype}, expected "
                f"{' or '.join(types)}; set topics.{role}.topic in the config"
            )
        return RoleTopic(wanted, topic.msgtype)
    candidates = [t for t in info.topics.values() if t.msgtype in types]
    if len(candidates) == 1:
        found = candidates[0]
        log.warning(
            "%s: no topic %s; using %s (%s) as the %s", path, wanted, found.name,
            found.msgtype, role,
        )
        return RoleTopic(found.name, found.msgtype)
    why = "several topics" if candidates else "no topic"
    lost = any(DEFINITIONS_LOST in w for w in info.warnings)
    raise TopicError(
        f"{path}: no {role} topic {wanted}, and {why} of type {' or '.join(types)}; "
        f"topics present: {topic_table(info)}; set topics.{role}.topic in the config"
        + ("; or the topic was lost: a damaged chunk held the definitions of some channels "
           "(connections, in a ROS1 bag), whose messages were skipped (see the warning)"
           if lost else "")
    )


def resolve_topics(
    path: Path, info: RecordingInfo, config: cfg.ExtractConfig
) -> dict[str, RoleTopic]:
    """Every role's topic; raises TopicError naming the topics present when one is missing
    (EmptyRecordingError when the recording holds no message at all)."""
    if info.message_count == 0:
        raise EmptyRecordingError(
            f"{path}: the recording holds no messages (topics: {topic_table(info)}); "
            "nothing to extract"
        )
    t = config.topics
    wanted = {"camera": t.camera.topic, "lidar": t.lidar.topic, "plan": t.plan.topic,
              "mode": t.mode.topic}
    out = {}
    for role, topic in wanted.items():
        # The drive mode is a field path into any message type, so a configured mode topic
        # of another type is accepted; found by type, it must be the Terrabot message.
        out[role] = resolve_topic(
            path, info, role, topic, ROLE_TYPES[role], mode_field_any_type=role == "mode"
        )
    return out


def resolve_camera_info(path: Path, info: RecordingInfo, config: cfg.ExtractConfig) -> RoleTopic:
    """The CameraInfo topic, for ``--intrinsics camera-info``."""
    wanted = config.topics.camera_info or "(none configured)"
    return resolve_topic(path, info, "camera_info", wanted, cfg.CAMERA_INFO_TYPES)
