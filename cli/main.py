"""The ``paad-data`` command: a typer app whose commands live one per module in this package.

Every module here except this one and those starting with ``_`` defines ``register(app)``.
Errors from the library (``PaadError``) end as one line on stderr and the error's exit code;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import importlib
import logging
import pkgutil
import sys

import typer

import paad_data
from paad_data.errors import PaadError

app = typer.Typer(
    name="paad-data",
    help="Turn robot recordings into PAAD failure-prediction training data, and train PAAD.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_state = {"debug": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"paad-data {paad_data.__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Show the version and exit."
    ),
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks of errors."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log more detail."),
) -> None:
    _state["debug"] = debug
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(levelname)s: %(message)s",
        stream=sys.stderr,
    )


def _register_commands() -> None:
    package = importlib.import_module("paad_data.cli")
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.name in {"main"} or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"paad_data.cli.{info.name}")
        module.register(app)


_register_commands()


def run() -> None:
    """Console entry point: run the app, turning library errors into one line."""
    try:
        # Without standalone mode, click returns (not raises) a command's typer.Exit code.
        code = app(standalone_mode=False)
        if isinstance(code, int) and code:
            sys.exit(code)
    except PaadError as err:
        if _state["debug"]:
            raise
        typer.echo(f"paad-data: error: {err}", err=True)
        sys.exit(err.exit_code)
    except KeyboardInterrupt:
        typer.echo("paad-data: interrupted", err=True)
        sys.exit(130)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("paad-data: aborted", err=True)
        sys.exit(1)
    except Exception as err:  # click usage errors and the like
        import click

        if isinstance(err, click.ClickException):
            err.show()
            sys.exit(err.exit_code)
        if _state["debug"]:
            raise
        typer.echo(f"paad-data: internal error: {type(err).__name__}: {err} "
                   "(rerun with --debug for the traceback)", err=True)
        sys.exit(70)
