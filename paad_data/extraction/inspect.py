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
    summary = _describe(str(path), info, path.name, config)
    try:
        out = RecordingPass(path, config, msg_dirs).run(None)
    except PaadError as err:
        summary["extract"] = {"ok": False, "error": str(err)}
        if config.health.enabled and info.message_count:
            summary["health"] = _timing(path, config, msg_dirs)
        return summary
    summary["warnings"] = list(out.info.warnings)  # with those found while reading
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


def _describe(shown: str, info: Any, name: str, config: ExtractConfig) -> dict[str, Any]:
    """What the recording's index says: format, topics, counts, times, warnings."""
    duration = info.duration_s
    topics = [
        {"topic": t.name, "type": t.msgtype, "count": t.count,
         "rate_hz": round(t.count / duration, 2) if duration > 0 else None,
         "message_encoding": t.message_encoding, "schema_encoding": t.schema_encoding}
        for t in info.topics.values()
    ]
    return {
        "path": shown, "format": info.format, "profile": info.profile,
        "messages": info.message_count,
        "duration_s": round(duration, 3), "start_ns": info.start_ns,
        "start_day": recording_day(info.start_ns, name, config) if info.message_count
        else None,
        "topics": topics, "warnings": list(info.warnings),
    }


def inspect_location(
    location: Path | str, config: ExtractConfig | None = None, msg_dirs: Sequence[Path] = (),
    *, full: bool = False,
) -> dict[str, Any]:
    """``inspect_recording`` for a path or a URL. A remote MCAP (its summary) or ROS1 bag
    (its index) is read with ranged requests (``bytes_read``, ``requests`` and ``size``
    say how much), and what extraction would make of it is left out unless ``full``;
    other remote recordings, and any with ``full``, are staged first. The readers'
    warnings are the report's ``warnings``, not log lines as well."""
    from paad_data.recording.reader import warnings_reported

    with warnings_reported():
        return _inspect_location(location, config, msg_dirs, full=full)


def _inspect_location(
    location: Path | str, config: ExtractConfig | None, msg_dirs: Sequence[Path], *, full: bool,
) -> dict[str, Any]:
    import tempfile

    from paad_data.recording.remote import origin, ranged, stage
    from paad_data.storage.location import is_url, redact

    if not is_url(location):
        return inspect_recording(Path(location), config, msg_dirs)
    url = str(location)
    opened = None if full else ranged(url, msg_dirs)
    if opened is None:
        with tempfile.TemporaryDirectory(prefix="paad-inspect-") as tmp:
            local, found = stage(url, Path(tmp))
            summary = inspect_recording(local, config, msg_dirs)
        summary.update(path=redact(url), size=found.size, bytes_read=found.size)
        return summary
    store, remote = opened
    with store as rec:
        info = rec.info
    summary = _describe(redact(url), info, remote.name, config or ExtractConfig())
    summary["extract"] = {"ok": None, "error": "not run: reading every chunk of a remote "
                          "recording; give --full"}
    summary.update(size=origin(url).size, bytes_read=remote.bytes_read,
                   requests=remote.requests)
    return summary
