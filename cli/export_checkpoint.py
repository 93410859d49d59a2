"""``paad-data export-checkpoint``: a trained model in the authors' checkpoint layout, so
their test script and ROS node load it."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import typer
from paad_data.cli._common import console

from paad_data.errors import UsageError


def export_checkpoint(
    checkpoint: Path = typer.Argument(
        ..., metavar="CHECKPOINT", help="A paad-data checkpoint: RUN_DIR/best.pt."
    ),
    layout: Literal["reference"] = typer.Option(
        "reference", "--layout", help="reference: the authors' trained PAAD state dict."
    ),
    output: Path = typer.Option(..., "-o", "--output", help="File to write, e.g. paad.pth."),
) -> None:
    """Write CHECKPOINT's weights in the authors' layout (the paad architecture only)."""
    from paad_data.model.checkpoint import export_checkpoint as run_export
    from paad_data.model.layouts import REFERENCE_TENSORS
    from paad_data.paths import require_checkpoint

    if layout != "reference":
        raise UsageError(f"--layout {layout}: only reference can be written")
    require_checkpoint(checkpoint)
    from paad_data.cli._storage import local_only

    path = run_export(checkpoint, local_only(output, "--output") or output, layout)
    console.print(f"wrote {path}: {REFERENCE_TENSORS} tensors in the authors' trained-PAAD "
                  "layout (load with model.load_state_dict(torch.load(path)))",
                  highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("export-checkpoint")(export_checkpoint)
