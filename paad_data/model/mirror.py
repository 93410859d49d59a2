"""Mirrored datapoints for the balanced training set: image flipped left-right, plan y
negated and its path image drawn anew, LiDAR reversed (the scan runs right to left)."""

from __future__ import annotations

import numpy as np

from paad_data import names
from paad_data.config import CameraConfig
from paad_data.render.projection import render_path_image


def mirror_sample(field: str, sample: np.ndarray) -> np.ndarray:
    """One sample of a shard array, mirrored (a view where it can be). The path image is
    not mirrored here: it is drawn anew from the mirrored plan (``mirror_path_image``)."""
    if field == names.ARR_IMAGE:
        return sample[:, ::-1]
    if field == names.ARR_LIDAR:
        return sample[::-1]
    if field == names.ARR_PATH_XY:
        mirrored: np.ndarray = sample * np.array([1.0, -1.0], dtype=sample.dtype)
        return mirrored
    return sample


def mirror_path_image(path_xy: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """The path image of a mirrored datapoint: the plan with y negated, drawn anew, as the
    PAAD reference does (Pillow's wide line is not mirror-symmetric to the pixel)."""
    return render_path_image(mirror_sample(names.ARR_PATH_XY, path_xy), camera)
