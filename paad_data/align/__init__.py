"""Pure alignment: the tick grid, the causal as-of join, disengagements and labels."""

from paad_data.align.batch import BatchResult, align_batch
from paad_data.align.grid import asof_index, stale_mask, tick_grid, tick_time_ns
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
    "NO_DISENGAGEMENT", "ROLES", "SELECT_RULES", "AlignSettings", "BatchResult", "Sample",
    "StampTracker", "StreamingAligner", "align_batch", "asof_index", "censored", "disengagements",
    "horizon_labels", "next_disengagement", "stale_mask", "tick_grid", "tick_time_ns",
]
