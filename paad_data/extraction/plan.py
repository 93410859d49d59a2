"""What an extraction has to do: the complete shards by recording, which recordings are
unchanged since their shard, a job for each of the others; and the run's outcome."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.config import ExtractConfig, HealthConfig
from paad_data.errors import IncompleteRunError
from paad_data.extraction.executors import Executor, Failure, Job, shown
from paad_data.extraction.pipeline import ProgressFn
from paad_data.extraction.shard import (
    ExtractResult,
    recording_day,
    recording_key,
    size_mtime,
)
from paad_data.health import summary_line
from paad_data.storage.location import Location, basename, is_url, text
from paad_data.store import layout
from paad_data.store.hashing import recording_sha256
from paad_data.store.index import complete_shards

log = logging.getLogger(__name__)


def existing_shards(dataset: Path) -> dict[str, tuple[str, dict[str, Any]]]:
    """Complete shards by recording path: ``{path: (shard, attrs)}``."""
    found: dict[str, tuple[str, dict[str, Any]]] = {}
    for shard in complete_shards(dataset):
        try:
            attrs = layout.shard_attrs(dataset, shard)
            found[str(attrs[names.ATTR_RECORDING]["path"])] = (shard, attrs)
        except Exception as err:  # a damaged shard is re-extracted, not trusted
            log.warning("%s: unreadable shard (%s); ignored", shard, err)
    return found


def health_changes(attrs: dict[str, Any], config: ExtractConfig) -> list[str]:
    """The ``[health]`` settings that differ from those a shard was measured with
    (``name old -> new``); none for a shard from before health (no settings stored) or
    when health is off in both. The thresholds are not in the config hash (they change
    only the report, not the samples), so this is how a rerun knows the shard's report,
    its index flags and ``validate --health``'s verdict would differ."""
    stored = (attrs.get(names.ATTR_CONFIG) or {}).get("health")
    if not isinstance(stored, dict):
        return []
    now = dataclasses.asdict(config.health)
    was = dataclasses.asdict(HealthConfig()) | stored  # an option added later: its default
    if not was.get("enabled") and not now["enabled"]:
        return []
    return [f"{k} {was.get(k)} -> {v}" for k, v in now.items() if was.get(k) != v]


def day_change(attrs: dict[str, Any], config: ExtractConfig) -> str:
    """``old -> new`` where the config now gives the shard's recording another day than
    the shard holds (a ``[days]`` entry added, changed or removed), else ``""``."""
    name = (attrs.get(names.ATTR_RECORDING) or {}).get("name")
    start_ns = attrs.get(names.ATTR_START_NS)
    if not isinstance(name, str) or not isinstance(start_ns, int):
        return ""
    was, now = attrs.get(names.ATTR_DAY), recording_day(start_ns, name, config)
    return "" if was == now else f"{was} -> {now}"


def _up_to_date(path: Location, attrs: dict[str, Any], config: ExtractConfig) -> bool:
    if attrs.get(names.ATTR_CONFIG_HASH) != config.sha256():
        return False
    rec = attrs[names.ATTR_RECORDING]
    if is_url(path):
        from paad_data.recording.remote import origin

        found = origin(str(path))  # no hash without a download: size and time decide
        return [rec.get("size"), rec.get("mtime_ns")] == [found.size, found.mtime_ns]
    if [rec.get("size"), rec.get("mtime_ns")] == list(size_mtime(Path(path))):
        return True
    return bool(rec.get("sha256") == recording_sha256(Path(path)))


def plan(paths: Sequence[Location], existing: dict[str, tuple[str, dict[str, Any]]],
         config: ExtractConfig, *, force: bool) -> tuple[list[ExtractResult | None], list[Job]]:
    """The results of the recordings left alone (unchanged since their shard), by slot,
    and a job for each of the others (None in its slot)."""
    results: list[ExtractResult | None] = []
    jobs: list[Job] = []
    given = {basename(str(p)) if is_url(p) else Path(p).name for p in paths}
    if unknown := sorted(set(config.days) - given):
        log.warning("the config's [days] names recordings not given here (a typo?): %s; "
                    "those entries are not used", ", ".join(unknown))
    for path in paths:
        known = existing.get(recording_key(path))
        if known is not None and not force and _up_to_date(path, known[1], config):
            changed = health_changes(known[1], config)
            day = day_change(known[1], config)
            if day:  # the day is not in the config hash: a [days] entry changed it
                log.info("%s: day changed since shard %s (%s, [days] of the config); "
                         "extracting again", text(path), known[0], day)
            elif not changed:
                log.info("%s: already extracted into %s; unchanged", text(path), known[0])
                attrs = known[1]
                results.append(ExtractResult(
                    shown(path), known[0], attrs[names.ATTR_N_SAMPLES], attrs[names.ATTR_DROPS],
                    attrs[names.ATTR_SKIPS], True, summary_line(attrs.get(names.ATTR_HEALTH))))
                continue
            else:
                # Same samples, another report: extracted again (the only exact way to have
                # the findings, the index's flags and validate --health as the settings say).
                log.info("%s: health settings changed since shard %s (%s); extracting again",
                         text(path), known[0], ", ".join(changed))
        jobs.append(Job(len(results), path, known[0] if known else None))
        results.append(None)
    return results, jobs


def outcome_of(dataset: Location, paths: Sequence[Location],
               results: list[ExtractResult | None], failures: Sequence[Failure]
               ) -> list[ExtractResult]:
    """What completed; IncompleteRunError listing the failures, if any."""
    done = [r for r in results if r is not None]
    if failures:
        lines = "; ".join(f"{f.recording}: {f.error}" for f in failures)
        raise IncompleteRunError(
            f"{text(dataset)}: {len(failures)} of {len(paths)} recording(s) failed, the index "
            f"holds the other {len(done)}: {lines}; fix them and rerun (done ones are kept)",
            completed=done, failed=failures)
    return done


def run_jobs(pool: Executor, jobs: list[Job], results: list[ExtractResult | None], *,
             target: Location, config: ExtractConfig, msg_dirs: Sequence[Path],
             progress: ProgressFn | None, single: bool) -> list[Failure]:
    """Run ``jobs`` on ``pool`` into ``target`` (a dataset folder or URL), filling their
    slots of ``results``; the failures. With ``single`` (one recording given), its
    failure is raised as its own error, with its own exit code."""
    outcome = pool.run(jobs, target, config, tuple(msg_dirs), progress)
    for job in jobs:
        if job.slot in outcome.results:
            results[job.slot] = outcome.results[job.slot]
    if single and outcome.failures and outcome.failures[0].exception is not None:
        raise outcome.failures[0].exception
    return list(outcome.failures)

