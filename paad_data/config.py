"""The extraction config: frozen dataclasses, loaded from TOML, checked against the schema.

Defaults are the TerraSentia set-up of REFERENCE.md. ``ExtractConfig.to_dict`` is stored in
every shard, and its hash decides whether a recording must be extracted again.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

from paad_data import names
from paad_data.errors import ConfigError
from paad_data.resources import load_json_schema

StampSource = Literal["header", "receive"]
_T = TypeVar("_T")

CAMERA_TYPES = ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")
LIDAR_TYPES = ("sensor_msgs/msg/LaserScan",)
PLAN_TYPES = ("geometry_msgs/msg/PoseArray", "nav_msgs/msg/Path")
MODE_TYPES = ("fpn_msgs/msg/Terrabot",)
CAMERA_INFO_TYPES = ("sensor_msgs/msg/CameraInfo",)


@dataclass(frozen=True)
class TopicConfig:
    """One input stream: its topic name, where its time comes from, how stale it may be."""

    topic: str
    stamp: StampSource = "header"
    max_age_s: float = 0.2


@dataclass(frozen=True)
class LidarConfig(TopicConfig):
    n_beams: int = 1081
    on_wrong_beams: Literal["skip", "resample"] = "skip"


@dataclass(frozen=True)
class ModeConfig(TopicConfig):
    field: str = "drive_mode"
    autonomous_value: int = 2


@dataclass(frozen=True)
class TopicsConfig:
    camera: TopicConfig = TopicConfig("/terrasentia/usb_cam_node/rotated/compressed", "header", 0.2)
    lidar: LidarConfig = LidarConfig("/terrasentia/scan", "header", 0.2)
    plan: TopicConfig = TopicConfig("/terrasentia/mpc_node/mpc_pred_vals", "header", 0.5)
    mode: ModeConfig = ModeConfig("/terrasentia/nav_mode", "header", 1.0)
    camera_info: str = ""


@dataclass(frozen=True)
class SamplingConfig:
    rate_hz: float = 3.0
    horizon: int = 10
    reaction_s: float = 0.0
    # Which message of a stream a tick takes: the latest stamped at or before it ("stamp"),
    # or the latest received at or before it ("receive": what an onboard node holds).
    select: Literal["stamp", "receive"] = "stamp"


@dataclass(frozen=True)
class CameraConfig:
    """The pinhole camera of the path projection (REFERENCE.md)."""

    focal_px: float = 460.0
    cx_px: float = 160.0
    cy_px: float = 120.0
    height_m: float = 0.23
    width_px: int = 320
    height_px: int = 240
    crop_top: int = 112
    line_px: int = 6
    min_x_m: float = 0.05
    n_path_points: int = 9
    intrinsics: Literal["config", "camera-info"] = "config"


@dataclass(frozen=True)
class OutputConfig:
    chunk_samples: int = 32
    compressor: Literal["none", "blosc-lz4", "zstd"] = "blosc-lz4"
    # Camera frames decoded from JPEG do not compress with lz4 (docs/performance.md); used
    # by image = "raw" only (stored JPEG/PNG files are not compressed again).
    image_compressor: Literal["none", "blosc-lz4", "zstd"] = "none"
    # "source": each frame stored as its JPEG/PNG file, the recording's own bytes where the
    # frame is a JPEG/PNG at the output size, else encoded once (image_reencode, at
    # jpeg_quality); "raw": decoded uint8 RGB pixels, as datasets before format 3.
    image: Literal["source", "raw"] = "source"
    jpeg_quality: int = 95
    image_reencode: Literal["jpeg", "png"] = "jpeg"


@dataclass(frozen=True)
class HealthConfig:
    """Recording health (docs/health.md): what counts as a finding, when a finding fails
    ``validate --health``, and which flagged samples extraction drops. Only the ``drop_*``
    keys change what is written, so only they enter the config hash; a shard measured with
    other settings is extracted again all the same (``extraction.plan.health_changes``)."""

    enabled: bool = True
    gap_factor: float = 3.0  # a gap: more than this many median periods without a message
    gap_min_s: float = 0.05  # ... and more than this
    gap_fail_s: float = 2.0
    latency_s: float = 0.5  # receive minus stamp, p99
    latency_fail_s: float = 2.0
    stamp_jump_s: float = 0.5  # stamp step minus receive step
    frozen_camera_s: float = 1.0  # identical frames in a row
    frozen_camera_fail_s: float = 5.0
    dark_level: int = 10  # a black frame: 95 % of its pixels at or below this (0..255)
    dark_camera_fail_s: float = 2.0  # black or saturated frames in a row
    blinded_fraction: float = 0.9  # a blinded scan: this share of beams non-finite or range_max
    blinded_lidar_s: float = 0.5
    blinded_lidar_fail_s: float = 5.0
    frozen_lidar_s: float = 1.0  # identical scans in a row
    frozen_lidar_fail_s: float = 5.0
    stale_plan_s: float = 1.0  # an unchanged plan while autonomous
    stale_plan_fail_s: float = 3.0
    flap_changes: int = 3  # drive-mode changes within flap_window_s
    flap_window_s: float = 1.0
    flap_fail_changes: int = 6
    stale_ticks_fraction: float = 0.05  # ticks a stream cost (dropped as stale)
    stale_ticks_fail_fraction: float = 0.25
    drop_frozen_camera: bool = False
    drop_blinded_lidar: bool = False
    drop_frozen_lidar: bool = False
    drop_stale_plan: bool = False

    def drops(self) -> dict[str, bool]:
        """The ``drop_*`` options by finding kind (``camera_frozen``, ...)."""
        return {"camera_frozen": self.drop_frozen_camera, "lidar_blinded": self.drop_blinded_lidar,
                "lidar_frozen": self.drop_frozen_lidar, "plan_stale": self.drop_stale_plan}


@dataclass(frozen=True)
class ExtractConfig:
    topics: TopicsConfig = field(default_factory=TopicsConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    health: HealthConfig = field(default_factory=HealthConfig)
    # Per-recording day override: recording name (file or folder name) -> "YYYY-MM-DD".
    days: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def sha256(self) -> str:
        """Hash of the settings that change what extraction writes (day overrides excluded)."""
        data = self.to_dict()
        data.pop("days")
        # Health thresholds only describe the data; the drop options change it (and an
        # unchanged default keeps the hash of shards written before health existed).
        health = data.pop("health")
        drops = {k: v for k, v in health.items() if k.startswith("drop_") and v}
        if drops:
            data["health"] = drops
        data["path_drawing"] = names.PATH_DRAWING
        text = json.dumps(data, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> ExtractConfig:
        validate_config_dict(data, source)
        _check_days(data.get("days", {}), source)
        topics = data.get("topics", {})
        default = TopicsConfig()
        config = cls(
            topics=TopicsConfig(
                camera=_merge(default.camera, topics.get("camera", {})),
                lidar=_merge(default.lidar, topics.get("lidar", {})),
                plan=_merge(default.plan, topics.get("plan", {})),
                mode=_merge(default.mode, topics.get("mode", {})),
                camera_info=topics.get("camera_info", default.camera_info),
            ),
            sampling=_merge(SamplingConfig(), data.get("sampling", {})),
            camera=_merge(CameraConfig(), data.get("camera", {})),
            output=_merge(OutputConfig(), data.get("output", {})),
            health=_merge(HealthConfig(), data.get("health", {})),
            days=dict(data.get("days", {})),
        )
        check_camera(config.camera, source)
        return config


def check_camera(camera: CameraConfig, source: str = "config") -> None:
    """The checks across keys that the schema, one key at a time, cannot make: the path
    image is the camera view's rows from ``crop_top`` down to ``height_px``."""
    if camera.crop_top >= camera.height_px:
        raise ConfigError(f"{source}: camera.crop_top {camera.crop_top} must be below "
                          f"camera.height_px {camera.height_px} (the path image is the camera "
                          "view's rows from crop_top down)")


def _check_days(days: dict[str, str], source: str) -> None:
    """ConfigError naming the ``[days]`` entries that are not calendar dates (the schema
    checks their form only: ``2021-13-45`` has it)."""
    bad = []
    for name, day in days.items():
        try:
            dt.date.fromisoformat(day)
        except ValueError:
            bad.append(f"{json.dumps(name)} = {json.dumps(day)}")
    if bad:
        raise ConfigError(f"{source}: days: not a calendar date (YYYY-MM-DD): "
                          f"{', '.join(bad)}")


def _merge(default: _T, values: dict[str, Any]) -> _T:
    return dataclasses.replace(default, **values)  # type: ignore[type-var]


def validate_config_dict(data: dict[str, Any], source: str) -> None:
    """Check ``data`` against ``schemas/config.schema.json``; every problem in one message."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_json_schema("config.schema.json"))
    problems = sorted(validator.iter_errors(data), key=lambda e: list(map(str, e.path)))
    if problems:
        parts = []
        for err in problems:
            where = ".".join(str(p) for p in err.path) or "(top level)"
            parts.append(f"{where}: {err.message}")
        raise ConfigError(f"{source}: {len(parts)} problem(s): " + "; ".join(parts))


def load_config(path: Path | None) -> ExtractConfig:
    """Load a TOML config file, or the defaults when ``path`` is None."""
    if path is None:
        return ExtractConfig()
    if path.is_dir():
        raise ConfigError(f"{path} is a folder, not a config file; give a TOML file (`paad-data "
                          "extract --print-config > paad-extract.toml` writes the defaults)")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a text file (byte {err.start} is not UTF-8); give a TOML "
                          "config file") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot be read ({err.strerror or err})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    # A paad.toml may hold other sections; the extraction config lives under [extract].
    if "extract" in data and isinstance(data["extract"], dict):
        data = data["extract"]
    return ExtractConfig.from_dict(data, source=str(path))


def config_to_toml(config: ExtractConfig) -> str:
    """The config as TOML text (what ``paad-data extract --print-config`` prints)."""
    lines: list[str] = ["# paad-data extraction config (defaults: TerraSentia, REFERENCE.md)"]
    data = config.to_dict()
    topics = data.pop("topics")
    camera_info = topics.pop("camera_info")
    lines.append("\n[topics]")
    lines.append(f"camera_info = {json.dumps(camera_info)}")
    for role, values in topics.items():
        lines.append(f"\n[topics.{role}]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in values.items())
    days = data.pop("days")
    for section, values in data.items():
        lines.append(f"\n[{section}]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in values.items())
    lines.append("\n[days]  # recording name = \"YYYY-MM-DD\", overrides the recording's day")
    lines.extend(f"{json.dumps(k)} = {json.dumps(v)}" for k, v in days.items())
    return "\n".join(lines) + "\n"


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    return json.dumps(value)
