"""``paad-data validate``: check a dataset's files and invariants; optional array checksums."""

from __future__ import annotations

import json

import typer
from paad_data.cli._common import console, err_console

from paad_data.store.validate import array_checksums, require_valid, validate_dataset


def validate(
    dataset: str | None = typer.Argument(
        None, metavar="DATASET",
        help="Dataset folder or URL (default: paad.toml's [dataset] dir, else ./dataset)."
    ),
    checksums: bool = typer.Option(
        False, "--checksums",
        help="Print a sha256 of each array per shard: of its decoded values (of the stored "
        "bytes for JPEG/PNG frames).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON on stdout."),
    health: bool = typer.Option(
        False, "--health", help="Also gate on recording health: exit 15 when a finding passes "
        "its fail threshold (docs/health.md)."
    ),
) -> None:
    """Check DATASET against its format: every problem is listed; exit non-zero if any."""
    from paad_data.cli._storage import session

    from paad_data.health.gate import health_gate, require_healthy
    from paad_data.project import dataset_location

    where = session()
    given = dataset_location(dataset)
    local = where.dataset(given)
    report = validate_dataset(local)
    # A dataset with problems gets no checksums: its problems are listed, each once, and
    # the checksums would stop at the first damaged chunk.
    sums = array_checksums(local) if checksums and report.ok else None
    gate = health_gate(local) if health else None
    if as_json:
        data = report.to_dict()
        if sums is not None:
            data["checksums"] = sums
        if gate is not None:
            data["health"] = gate.to_dict()
        typer.echo(where.shown_text(json.dumps(data, indent=2)))  # the URL, not the copy
    else:
        for line in report.warnings:
            err_console.print(f"[yellow]warning:[/] {where.shown_text(line)}", highlight=False,
                              soft_wrap=True)
        for line in report.problems:
            err_console.print(f"[red]problem:[/] {where.shown_text(line)}", highlight=False,
                              soft_wrap=True)
        if sums is not None:
            for shard, arrays in sums.items():
                for name, info in arrays.items():
                    typer.echo(f"{info['sha256']}  {shard}/{name}")
        if report.ok:
            console.print(
                f"{where.shown(given)}: ok: {report.shards} shard(s), {report.samples} sample(s), "
                f"{len(report.split_folders)} split folder(s)",
                highlight=False,
                soft_wrap=True,
            )
        if gate is not None:
            _show_health(gate)
    require_valid(report)
    if gate is not None:
        require_healthy(gate)


def _show_health(gate: object) -> None:
    from paad_data.health.gate import HealthGate
    from paad_data.health.report import finding_text

    assert isinstance(gate, HealthGate)
    for shard, line in gate.summaries.items():
        console.print(f"{shard}: health: {line}", highlight=False, soft_wrap=True)
        for f in gate.failures.get(shard, []):
            err_console.print(f"[red]health fail:[/] {shard}: {finding_text(f)}",
                              highlight=False, soft_wrap=True)
    for shard in gate.unmeasured:
        err_console.print(f"[yellow]warning:[/] {shard}: no health measured (extracted before "
                          "it, or with health.enabled = false); extract again with --force",
                          highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("validate")(validate)
