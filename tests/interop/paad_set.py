"""A small set in the published PAAD format (CSV of bracketed lists plus PNG/JPEG images),
written the way the reference's files read: pandas-style quoting, `[a, b, ...]` lists."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np

HEADER = ["image_name", "pred_traj_x", "pred_traj_y", "lidar_scan", "label"]


def _floats(values: np.ndarray, digits: int) -> str:
    return "[" + ", ".join(f"{v:.{digits}g}" for v in values) + "]"


def make_rows(n: int, seed: int = 0, *, ext: str = ".png") -> list[dict[str, str]]:
    """``n`` datapoints: 9-point paths (some shorter, one with x < 0), 1081 ranges, labels
    monotone with a failure in every third row."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        k = 9 if i % 4 else 6
        x = 0.2 * np.arange(1, k + 1) + rng.normal(0, 0.01, k)
        if i == 2:
            x[-1] = -x[-1]  # the reference takes |x|
        y = rng.normal(0, 0.05, k).cumsum()
        lidar = rng.uniform(0.1, 8.0, 1081)
        label = np.zeros(10, int)
        if i % 3 == 0:
            label[rng.integers(0, 10):] = 1
        rows.append({
            "image_name": f"frame_{i:04d}{ext}",
            "pred_traj_x": _floats(x, 9),
            "pred_traj_y": _floats(y, 7),
            "lidar_scan": _floats(lidar, 6),
            "label": "[" + ", ".join(str(v) for v in label) + "]",
        })
    return rows


def write_set(folder: Path, rows: list[dict[str, str]], name: str = "labeled_data_train.csv",
              images: str = "images_train", seed: int = 0) -> tuple[Path, Path]:
    """Write ``rows`` as CSV and one 320 x 240 image per row; returns (csv, images dir)."""
    rng = np.random.default_rng(seed)
    image_dir = folder / images
    image_dir.mkdir(parents=True, exist_ok=True)
    for row in rows:
        bgr = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
        cv2.imwrite(str(image_dir / row["image_name"]), bgr)
    path = folder / name
    with path.open("w", newline="", encoding="utf-8") as dst:
        out = csv.DictWriter(dst, fieldnames=HEADER)
        out.writeheader()
        out.writerows(rows)
    return path, image_dir


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as src:
        return list(csv.DictReader(src))


def numbers(text: str) -> np.ndarray:
    """A bracketed list as the reference reads it: split on commas, float each."""
    return np.array([float(v) for v in text[1:-1].split(",")], dtype=np.float64)
