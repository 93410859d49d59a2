"""``paad-data inspect``: what a recording holds and what extraction would make of it.

Nothing is written and no frame is decoded; the sample count is therefore an upper bound
where camera frames turn out undecodable.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from paad_data.config import ExtractConfig
from paad_data.errors import PaadError
from paad_data.extraction.pipeline import RecordingPass
from paad_data.extraction.shard import recording_day
from paad_data.health.timing import topic_timing
from paad_data.recording import open_recording


def inspect_recording(
    path: Path, config: ExtractConfig | None = None, msg_dirs: Sequence[Path] = ()
) -> dict[str, Any]:
    """A JSON-ready summary; ``extract.error`` says why extraction would fail, if it would."""
    config = config or ExtractConfig()
    with open_recording(path, msg_dirs) as rec:
        info = rec.info
    duration = info.duration_s
    topics = [
        {"topic": t.name, "type": t.msgtype, "count": t.count,
         "rate_hz": round(t.count / duration, 2) if duration > 0 else None,
         "message_encoding": t.message_encoding, "schema_encoding": t.schema_encoding}
        for t in info.topics.values()
    ]
    summary: dict[str, Any] = {
        "path": str(path), "format": info.format, "profile": info.profile,
        "messages": info.message_count,
        "duration_s": round(duration, 3), "start_ns": info.start_ns,
        "start_day": recording_day(info.start_ns, path.name, config) if info.message_count
        else None,
        "topics": topics, "warnings": list(info.warnings),
    }
    try:
        out = RecordingPass(path, config, msg_dirs).run(None)
    except PaadError as err:
        summary["extract"] = {"ok": False, "error": str(err)}
        if config.health.enabled and info.message_count:
            summary["health"] = _timing(path, config, msg_dirs)
        return summary
    summary["autonomous_s"] = round(out.autonomous_s, 3)
    summary["disengagements"] = len(out.disengagements)
    summary["disengagement_ns"] = out.disengagements
    summary["extract"] = {
        "ok": out.n_samples > 0,
        "roles": {r: {"topic": t.topic, "type": t.msgtype} for r, t in out.topics.items()},
        "ticks": out.n_ticks, "samples": out.n_samples,
        "drops": dict(sorted(out.drops.items())), "skips": dict(sorted(out.skips.items())),
    }
    if out.n_samples == 0:
        summary["extract"]["error"] = "no samples: every tick is dropped"
    if out.health is not None:
        summary["health"] = out.health
    return summary


def _timing(path: Path, config: ExtractConfig, msg_dirs: Sequence[Path]) -> dict[str, Any]:
    """Every topic's timing health, where the extraction pass could not run; an error
    in this second read is reported in its place."""
    try:
        with open_recording(path, msg_dirs) as rec:
            return topic_timing(rec, config.health)
    except PaadError as err:
        return {"error": str(err), "findings": [], "streams": {}}
