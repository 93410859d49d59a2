"""Checks that a figure file is what its suffix says (imported by name from tests/viz and
tests/replay): a PNG that cv2 decodes, a PDF with its header and end-of-file marker, an
SVG that parses as XML with an <svg> root."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np

FORMATS = ("png", "pdf", "svg")


def check_figure_file(path: Path) -> None:
    """Assert ``path`` exists, is whole and parses as its format."""
    assert path.is_file(), path
    data = path.read_bytes()
    fmt = path.suffix.lstrip(".")
    if fmt == "png":
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.ndim == 3 and min(img.shape[:2]) > 100
        assert img.std() > 5  # not blank
    elif fmt == "pdf":
        assert data.startswith(b"%PDF-")
        assert b"%%EOF" in data[-64:]
    elif fmt == "svg":
        root = ET.fromstring(data)
        assert root.tag in ("svg", "{http://www.w3.org/2000/svg}svg")
        assert len(list(root.iter())) > 20  # something is drawn
    else:
        raise AssertionError(f"{path}: not a figure format")
    assert not list(path.parent.glob(".tmp-*"))
