"""``paad-data export-model``: a checkpoint's model as ONNX (or TorchScript) taking the raw
arrays as the shards hold them, with its JSON sidecar (docs/deploy.md)."""

from __future__ import annotations

from pathlib import Path

import typer
from paad_data.cli._common import console


def export_model(
    checkpoint: Path = typer.Argument(
        ..., metavar="CHECKPOINT", help="A checkpoint: RUN_DIR/best.pt."
    ),
    output: Path | None = typer.Option(
        None, "-o", "--output",
        help="Model file to write (default paad.onnx, or paad.ts with --torchscript); the "
        "sidecar goes beside it as FILE.json.",
    ),
    torchscript: bool = typer.Option(
        False, "--torchscript", help="Write TorchScript instead of ONNX (same inputs and "
        "outputs; needs torch where it runs)."
    ),
    opset: int = typer.Option(20, "--opset", help="ONNX opset (14 to 20)."),
    verify: bool = typer.Option(
        True, "--verify/--no-verify",
        help="Run the written model on a random batch and compare it with torch's.",
    ),
) -> None:
    """Write the model of CHECKPOINT as ONNX with a dynamic batch size, and its sidecar."""
    from paad_data.deploy.export import check_opset
    from paad_data.deploy.export import export_model as run_export
    from paad_data.paths import require_checkpoint

    check_opset(opset)
    require_checkpoint(checkpoint)
    fmt = "torchscript" if torchscript else "onnx"
    from paad_data.cli._storage import local_only

    out = local_only(output, "--output") or Path("paad.ts" if torchscript else "paad.onnx")
    done = run_export(checkpoint, out, fmt=fmt, opset=opset, verify=verify)
    check = ("not verified" if done.max_abs_diff is None
             else f"max abs difference from torch {done.max_abs_diff:.2g} on a random batch")
    console.print(f"wrote {done.model_file} ({fmt}; inputs {', '.join(done.inputs)}; output "
                  f"probabilities) and {done.sidecar}; {check}", highlight=False,
                  soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("export-model")(export_model)
