"""``paad-data inspect``: topics, rates, drive mode and what extraction would produce."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer
from paad_data.cli._common import console, err_console

from paad_data.config import load_config
from paad_data.errors import PaadError


def inspect(
    recordings: list[str] = typer.Argument(
        ..., metavar="RECORDINGS",
        help="Recordings or folders holding them; paths or URLs (s3://, https://, ...)."),
    full: bool = typer.Option(
        False, "--full", help="For a remote MCAP: also read every chunk to tell what extraction "
        "would make of it (by default only its summary is read, with ranged requests)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list on stdout."),
    config_file: Path | None = typer.Option(None, "--config", help="Extraction config (TOML)."),
    msg_dir: list[Path] = typer.Option([], "--msg-dir", metavar="DIR",
                                       help="Folder of .msg definitions (repeatable)."),
) -> None:
    """Summarise each recording without writing anything; a broken one gives one error line."""
    from paad_data.extraction.inspect import inspect_location
    from paad_data.recording.remote import found_recordings
    from paad_data.storage.fs import scrub
    from paad_data.storage.location import text

    config = load_config(config_file)
    paths = found_recordings(recordings)
    reports: list[dict[str, Any]] = []
    failed: list[int] = []
    for path in paths:
        try:
            report = inspect_location(path, config, msg_dir, full=full)
        except PaadError as err:
            failed.append(err.exit_code)
            line = error_line(text(path), err)
            reports.append({"path": text(path), "error": scrub(str(err))})
            if not as_json:
                err_console.print(line, highlight=False, soft_wrap=True, markup=False)
            continue
        reports.append(report)
        if not as_json:
            _show(report)
    if as_json:
        typer.echo(json.dumps(reports, indent=2))
    if failed:  # after every recording's report: the first failure's exit code
        raise typer.Exit(failed[0])


def error_line(path: object, err: PaadError) -> str:
    """``paad-data: error: PATH: ...`` as every command's errors end, the path named once
    (most errors begin with it already)."""
    text = str(err)
    named = text.startswith(f"{path}:") or str(path) in text.split(": ", 1)[0]
    from paad_data.storage.fs import scrub

    line = f"paad-data: error: {text}" if named else f"paad-data: error: {path}: {text}"
    return scrub(line)  # no signed URL's query, no secret of the environment


def _show(r: dict[str, Any]) -> None:
    from rich.table import Table

    table = Table(title=f"{r['path']} ({r['format']}, {r['duration_s']:.1f} s, "
                  f"{r['messages']} messages, day {r['start_day']})", title_justify="left")
    for col in ("topic", "type", "count", "rate_hz"):
        table.add_column(col, justify="right" if col in ("count", "rate_hz") else "left")
    for t in r["topics"]:
        table.add_row(t["topic"], t["type"], str(t["count"]), str(t["rate_hz"] or "-"))
    console.print(table)
    for w in r["warnings"]:
        console.print(f"  warning: {w}", highlight=False, soft_wrap=True)
    if "bytes_read" in r:
        console.print(f"  read {r['bytes_read']:,} of {r['size']:,} bytes", highlight=False)
    ex = r["extract"]
    if "roles" not in ex:
        verdict = "extract would fail" if ex["ok"] is False else "extract"
        console.print(f"  {verdict}: {ex['error']}", highlight=False, soft_wrap=True)
        if "health" in r:
            _show_health(r["health"])
        return
    console.print(
        f"  autonomous {r['autonomous_s']:.1f} s, {r['disengagements']} disengagement(s)",
        highlight=False,
    )
    drops = ", ".join(f"{k} {v}" for k, v in ex["drops"].items()) or "none"
    skips = ", ".join(f"{k} {v}" for k, v in ex["skips"].items()) or "none"
    verdict = f"{ex['samples']} samples" if ex["ok"] else "would fail: no samples"
    console.print(f"  extract: {verdict} from {ex['ticks']} ticks; dropped: {drops}; "
                  f"skipped: {skips}", highlight=False, soft_wrap=True)
    if "health" in r:
        _show_health(r["health"])


def _show_health(h: dict[str, Any]) -> None:
    """The health section: per stream its timing, per role its tick ages, then findings."""
    from paad_data.health import report

    if "error" in h:
        console.print(f"  health: not measured: {h['error']}", highlight=False, soft_wrap=True)
        return
    parts = []
    for role, s in h["streams"].items():
        lat = s.get("latency_s") or {}
        ages = h["ticks"]["roles"].get(role)
        tick = ("" if ages is None else
                f"; tick age p50/p99/max {ages.get('age_p50_s', '-')}/"
                f"{ages.get('age_p99_s', '-')}/{ages.get('age_max_s', '-')} s of "
                f"{ages['max_age_s']}, {100 * ages['stale_fraction']:.1f} % of ticks stale")
        parts.append(
            f"    {role}: {s.get('rate_hz') or '-'} Hz, largest gap {s.get('largest_gap_s', 0)} s"
            f" ({s.get('gaps', 0)} gaps), latency p50/p99/max "
            f"{lat.get('p50', '-')}/{lat.get('p99', '-')}/{lat.get('max', '-')} s, "
            f"{s.get('backwards', 0)} backwards, {s.get('jumps', 0)} jumps, "
            f"{s.get('duplicates', 0)} duplicates{tick}")
    console.print(f"  health: {report.summary_line(h)}", highlight=False, soft_wrap=True)
    for line in parts:
        console.print(line, highlight=False, soft_wrap=True)
    for line in report.lines(h):
        console.print(f"    finding: {line}", highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("inspect")(inspect)
