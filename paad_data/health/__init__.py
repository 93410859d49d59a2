"""Recording health: what is wrong with each recording's streams, measured during the
extraction's single pass (``Monitor`` watches every message the sample stage reads), turned
into findings with thresholds from the config's ``[health]`` table (``analyse``), and shown
as text, per-sample flags and a CI gate (``report``). docs/health.md explains each finding.
"""

from paad_data.health.analyse import HEALTH_VERSION, Span, spans_of
from paad_data.health.monitor import Monitor
from paad_data.health.report import (
    failing,
    finding_text,
    sample_flags,
    summary_line,
)

__all__ = ["HEALTH_VERSION", "Monitor", "Span", "failing", "finding_text", "sample_flags",
           "spans_of", "summary_line"]
