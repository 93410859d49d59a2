"""Pure alignment: the tick grid, the causal as-of join, disengagements and labels."""

from paad_data.align.grid import tick_time_ns
from paad_data.align.labels import (
    NO_DISENGAGEMENT,
    censored,
    disengagements,
    horizon_labels,
    next_disengagement,
)
from paad_data.align.stamps import StampTracker
from paad_data.align.stream import ROLES, SELECT_RULES, AlignSettings, Sample, StreamingAligner

__all__ = [
    "NO_DISENGAGEMENT", "ROLES", "SELECT_RULES", "AlignSettings", "Sample",
    "StampTracker", "StreamingAligner", "censored", "disengagements", "horizon_labels",
    "next_disengagement", "tick_time_ns",
]
