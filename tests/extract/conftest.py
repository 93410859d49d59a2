"""Fixtures: small ROS1 bags written with rosbags' writer (see bags.py)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
