"""paad_data.synth: a TerraSentia-like field simulator that writes real recordings.

``synthesize`` writes days x recordings into a folder; ``write_recording`` writes one.
Each recording gets a ground-truth sidecar (``truth_path``, ``read_truth``).
"""

from paad_data.synth.faults import Fault
from paad_data.synth.generate import (
    day_date,
    recording_name,
    start_time_ns,
    synthesize,
    write_recording,
)
from paad_data.synth.messages import MSGTYPES, RATES_HZ, TOPICS
from paad_data.synth.sidecar import read_truth, truth_path
from paad_data.synth.world import Knobs
from paad_data.synth.writers import FORMATS

__all__ = [
    "FORMATS",
    "MSGTYPES",
    "RATES_HZ",
    "TOPICS",
    "Fault",
    "Knobs",
    "day_date",
    "read_truth",
    "recording_name",
    "start_time_ns",
    "synthesize",
    "truth_path",
    "write_recording",
]
