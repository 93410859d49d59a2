"""Every on-disk name of a paad-data dataset, in one place.

A dataset folder::

    DATASET/
      dataset.json              format version and the paad-data version that wrote it
      shards/<shard>.zarr       one Zarr v3 group per recording (arrays below)
      index.parquet             one row per sample; written last
      splits/<name>/            train.parquet, test.parquet, [val.parquet], summary.json
"""

from __future__ import annotations

from typing import Final

# 2: path images drawn as the PAAD reference draws them (Pillow's 6 px line, curved
# joints); datasets of version 1 drew "pixel centre within 3 px of the polyline".
# 3: `image` may be a variable-length bytes array of stored JPEG/PNG files (dataset.json
# "image": "source", "raw" or "mixed"; each shard's `image` data type says which it holds).
# Version 2 datasets (decoded uint8 images) are read as they are.
DATASET_FORMAT_VERSION: Final = 3
READABLE_FORMAT_VERSIONS: Final = (2, 3)
META_IMAGE: Final = "image"  # dataset.json: "source", "raw" or "mixed" (format 3)
META_LEFT_OUT: Final = "left_out"  # dataset.json: recordings the last extract did not do
# How path images are drawn; part of every shard's config hash, so a shard drawn another
# way is extracted again.
PATH_DRAWING: Final = "pillow-line-curve"
DEFAULT_DATASET_DIR: Final = "dataset"
PROJECT_CONFIG_FILE: Final = "paad.toml"

DATASET_META_FILE: Final = "dataset.json"
SHARDS_DIR: Final = "shards"
SHARD_SUFFIX: Final = ".zarr"
INDEX_FILE: Final = "index.parquet"
SPLITS_DIR: Final = "splits"
DEFAULT_SPLIT_NAME: Final = "default"
SPLIT_SUMMARY_FILE: Final = "summary.json"
TMP_PREFIX: Final = ".tmp-"
# A shard moved aside while its replacement is renamed in (extract --force), the note in it
# naming that replacement, and the name it gets once it is only waiting to be deleted.
ASIDE_PREFIX: Final = ".tmp-old+"
REPLACED_BY_FILE: Final = "replaced-by"
TRASH_PREFIX: Final = ".tmp-trash+"

# Shard arrays (first axis: the shard's N samples).
ARR_IMAGE: Final = "image"  # (N, 240, 320, 3) uint8 RGB
ARR_PATH_IMAGE: Final = "path_image"  # (N, 128, 320) uint8, 255 on the path
ARR_PATH_XY: Final = "path_xy"  # (N, 9, 2) float32 metres, x forward, y left; NaN past the plan
ARR_LIDAR: Final = "lidar"  # (N, 1081) float32 ranges in metres
ARR_LABEL: Final = "label"  # (N, 10) uint8, 1 = failure at that step
ARR_STAMP: Final = "stamp_ns"  # (N,) int64 tick times
SHARD_ARRAYS: Final = (ARR_IMAGE, ARR_PATH_IMAGE, ARR_PATH_XY, ARR_LIDAR, ARR_LABEL, ARR_STAMP)

# Shard group attributes.
ATTR_RECORDING: Final = "recording"  # {"path", "name", "size", "sha256"}
ATTR_DAY: Final = "day"  # ISO date of the recording's start, UTC
ATTR_START_NS: Final = "start_ns"
ATTR_TOPICS: Final = "topics"  # {role: {"topic", "type"}}
ATTR_CONFIG: Final = "config"  # the full extraction config
ATTR_VERSION: Final = "paad_data_version"
ATTR_PATH_DRAWING: Final = "path_drawing"
ATTR_DROPS: Final = "drops"  # {reason: count} of dropped ticks
ATTR_SKIPS: Final = "skips"  # {reason: count} of skipped (damaged) messages
ATTR_N_SAMPLES: Final = "n_samples"
ATTR_CONFIG_HASH: Final = "config_sha256"
ATTR_HEALTH: Final = "health"  # the recording-health report (docs/health.md)

# index.parquet columns.
COL_SHARD: Final = "shard"
COL_ROW: Final = "row"
COL_STAMP: Final = "stamp_ns"
COL_RECORDING: Final = "recording"
COL_DAY: Final = "day"
COL_ANOMALOUS: Final = "anomalous"
COL_FIRST_FAILURE: Final = "first_failure_step"  # -1 when none
COL_RECORDING_START: Final = "recording_start_ns"  # lets `split --tz` recompute the day
# Optional (datasets before it lack it): finding kinds whose spans hold the sample, "" none.
COL_HEALTH: Final = "health"
INDEX_COLUMNS: Final = (
    COL_SHARD, COL_ROW, COL_STAMP, COL_RECORDING, COL_DAY, COL_ANOMALOUS, COL_FIRST_FAILURE,
    COL_RECORDING_START,
)

# Split file columns: the index columns plus these.
COL_FLIP: Final = "flip"  # bool: use the sample mirrored
COL_WEIGHT: Final = "weight"  # float32 loss weight, 1.0 unless --balance weights
SPLIT_TRAIN: Final = "train"
SPLIT_TEST: Final = "test"
SPLIT_VAL: Final = "val"

# The PAAD datapoint (REFERENCE.md).
IMAGE_H: Final = 240
IMAGE_W: Final = 320
CROP_TOP: Final = 112
PATH_IMAGE_H: Final = IMAGE_H - CROP_TOP  # 128
N_PATH_POINTS: Final = 9
N_LIDAR_BEAMS: Final = 1081
HORIZON: Final = 10

# The published PAAD dataset format: a CSV of bracketed lists plus one image file per row
# (docs/dataset-format.md, "The published PAAD format").
PAAD_COL_IMAGE: Final = "image_name"
PAAD_COL_PATH_X: Final = "pred_traj_x"  # forward coordinate of each path point, metres
PAAD_COL_PATH_Y: Final = "pred_traj_y"  # lateral (left) coordinate, metres
PAAD_COL_LIDAR: Final = "lidar_scan"  # N_LIDAR_BEAMS ranges, metres
PAAD_COL_LABEL: Final = "label"  # HORIZON integers 0/1
PAAD_CSV_COLUMNS: Final = (
    PAAD_COL_IMAGE, PAAD_COL_PATH_X, PAAD_COL_PATH_Y, PAAD_COL_LIDAR, PAAD_COL_LABEL,
)
PAAD_CSV_PREFIX: Final = "labeled_data_"  # export: labeled_data_<split>.csv
PAAD_IMAGES_PREFIX: Final = "images_"  # export: images_<split>/
PUBLISHED_SPLIT_NAME: Final = "published"  # splits/published/: the published partition
ATTR_SOURCE: Final = "source"  # imported shards: {"format", "csv", "images_dir", "split", ...}

# The dataset card (`paad-data card`): DATASET/README.md and its pictures in DATASET/card/.
CARD_FILE: Final = "README.md"
CARD_DIR: Final = "card"
CARD_TIMELINE: Final = "timeline.png"
CARD_PREVIEW: Final = "preview.png"

# `paad-data replay` outputs in OUT_DIR: one row per step, the counts, a picture per recording.
REPLAY_SCORES_FILE: Final = "scores.csv"
REPLAY_REPORT_FILE: Final = "report.json"
REPLAY_TIMELINE_DIR: Final = "timelines"  # timelines/<recording name>.png

# A dataset on object storage (docs/dataset-format.md, "On object storage"): a shard counts
# only once its manifest, written last, lists every object of it with size and sha256.
MANIFEST_SUFFIX: Final = ".zarr.manifest.json"
MANIFEST_FORMAT: Final = 1
# Where a local copy of a remote dataset keeps the manifests of the shards it holds.
MIRROR_STATE_DIR: Final = ".paad-remote"
