"""The console entry point. ``paad-data --version`` answers before typer (and so the
command line machinery) is imported; everything else goes to ``main.run``."""

from __future__ import annotations

import sys


def run() -> None:
    if sys.argv[1:] == ["--version"]:
        import paad_data

        print(f"paad-data {paad_data.__version__}")  # noqa: T201 - the command's output
        return
    from paad_data.cli.main import run as run_main

    run_main()
