"""The ``paad-data`` command: a typer app whose commands live one per module in this package.

Each command module defines ``register(app)``; ``COMMANDS`` names them, with the line
that ``paad-data --help`` shows, so that a command's module (and what it imports) is
imported only when that command runs: ``--help`` and ``--version`` import none of them.
Errors from the library (``PaadError``) end as one line on stderr and the error's exit
code; usage errors get click's message, a "Try ... --help" line and exit 2; ``--debug``
also shows the traceback (before that line), with the same exit code.
"""

from __future__ import annotations

import importlib
import logging
import sys
import traceback
from typing import Any

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup

import paad_data
from paad_data.errors import PaadError, caused_by_interrupt

# command: (module in this package, the one-line help of `paad-data --help`)
COMMANDS: dict[str, tuple[str, str]] = {
    "card": ("card", "Write DATASET/README.md (sources, config, counts per day) with "
             "its pictures in card/."),
    "demo": ("demo", "Synthesise field recordings, extract them, split by day, train "
             "briefly and evaluate."),
    "evaluate": ("evaluate", "Score SPLIT over every (datapoint, step); write predictions, "
                 "PR curve, score density."),
    "export-checkpoint": ("export_checkpoint", "Write CHECKPOINT's weights in the authors' "
                          "layout (the paad architecture only)."),
    "export-model": ("export_model", "Write the model of CHECKPOINT as ONNX taking raw "
                     "sensor arrays (normalised inside), and its JSON sidecar."),
    "export-paad": ("export_paad", "Write OUTPUT/labeled_data_<split>.csv and "
                    "OUTPUT/images_<split>/ (all: whole dataset)."),
    "extract": ("extract", "Extract RECORDINGS into DATASET/shards and rebuild "
                "DATASET/index.parquet."),
    "import-paad": ("import_paad", "Import CSV_FILE and IMAGES_DIR as one shard; bad rows "
                    "are reported by line number."),
    "inspect": ("inspect", "Summarise each recording without writing anything; a broken one "
                "gives one error line."),
    "preview": ("preview", "Draw datapoints: camera image with the path (green to red by "
                "label), LiDAR from above."),
    "replay": ("replay", "Replay RECORDINGS through the model of --checkpoint; report "
               "detections per recording."),
    "split": ("split", "Write DATASET/splits/NAME/{train,test,val}.parquet and summary.json: "
              "no day in two splits."),
    "synth": ("synth", "Write DAYS x RECORDINGS-PER-DAY simulated recordings (camera, LiDAR, "
              "MPC plan, drive mode)."),
    "train": ("train", "Train PAAD; after each epoch, score the test (or val) split; keep "
              "best.pt and last.pt."),
    "validate": ("validate", "Check DATASET against its format: every problem is listed; "
                 "exit non-zero if any."),
}


class Interrupted(Exception):  # noqa: N818 - what the user did, not an error
    """Ctrl-C during a command; its message, where given, says what was done and how to go
    on. ``run`` prints ``paad-data: interrupted; MESSAGE`` and exits 130."""


class _Argument(TyperArgument):
    """A positional argument in the help as click shows one: ``RECORDINGS...``,
    ``CHECKPOINT`` or ``[DATASET]`` in the usage line (typer's own marks a required one
    ``{CHECKPOINT}``), and no Python type (``<list[str]>``) beside its help."""

    def display_type_rich(self, ctx: Any) -> str | None:  # noqa: ARG002 - typer's signature
        return None

    def _rich_display_name(self) -> str:
        return self.display_name_raw + ("..." if self.nargs != 1 else "")

    def _usage_display_name(self) -> str:
        name = self.display_name_raw if self.required else f"[{self.display_name_raw}]"
        return name + ("..." if self.nargs != 1 else "")


class _LazyGroup(TyperGroup):
    """Commands imported on first use; the group's help lists them from ``COMMANDS``."""

    _listing = False

    def list_commands(self, ctx: Any) -> list[str]:  # noqa: ARG002 - click's signature
        return list(COMMANDS)

    def get_command(self, ctx: Any, cmd_name: str) -> Any:  # noqa: ARG002
        entry = COMMANDS.get(cmd_name)
        if entry is None:
            return None
        module_name, short = entry
        if self._listing:  # the group's own --help: the line, not the module
            return TyperCommand(cmd_name, help=short)
        module = importlib.import_module(f"paad_data.cli.{module_name}")
        sub = typer.Typer(add_completion=False, pretty_exceptions_enable=False,
                          rich_markup_mode=None)
        module.register(sub)
        command = typer.main.get_command(sub)
        command.name = cmd_name
        for param in command.params:
            if type(param) is TyperArgument:
                param.__class__ = _Argument  # the same fields; only the help differs
        return command

    def invoke(self, ctx: Any) -> Any:
        # typer turns KeyboardInterrupt into a silent Exit(130): the command's own
        # Interrupted (what was done, how to go on) or a plain one reaches ``run`` instead.
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            pass
        except Interrupted:
            raise
        except Exception as err:  # Ctrl-C that a library turned into its own error
            if not caused_by_interrupt(err):
                raise
        # Raised past the except, so that no traceback keeps the interrupted frames alive:
        # generators in them (a loader's) close now and stop their threads, which would
        # otherwise still run as the interpreter shuts down.
        import gc

        gc.collect()
        raise Interrupted()

    def format_help(self, ctx: Any, formatter: Any) -> None:
        self._listing = True
        try:
            super().format_help(ctx, formatter)
        finally:
            self._listing = False


app = typer.Typer(
    name="paad-data",
    cls=_LazyGroup,
    # Plain click help: no rich import for --help (a quarter of a second), and the layout
    # click users know.
    rich_markup_mode=None,
    help="Turn robot recordings into PAAD failure-prediction training data, and train PAAD.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_state = {"debug": False}
LOG_FORMAT = "%(levelname)s: %(message)s"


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
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format=LOG_FORMAT,
                        stream=sys.stderr)
    for handler in logging.getLogger().handlers:  # the one on stderr (basicConfig's)
        if isinstance(handler, logging.StreamHandler) and handler.stream is sys.stderr:
            handler.setFormatter(_ShownFormatter(LOG_FORMAT))
    quiet_libraries(verbose)


class _ShownFormatter(logging.Formatter):
    """Log records as the error lines are: the local copies of the command's URLs named by
    those URLs, and no signed URL's query or secret from the environment (a record's
    lines, a traceback's among them, kept as they are)."""

    def format(self, record: logging.LogRecord) -> str:
        from paad_data.cli._storage import shown_text

        from paad_data.storage.fs import redact_secrets

        return redact_secrets(shown_text(super().format(record)))  # lines kept (tracebacks)


# The storage libraries log their credential look-ups at INFO and, at DEBUG, every request
# with its Authorization header (the access key id): INFO at most, even with --verbose.
STORAGE_LOGGERS = ("botocore", "aiobotocore", "boto3", "s3fs", "gcsfs", "fsspec", "urllib3",
                   "aiohttp", "google.auth", "adlfs", "azure")
# Dask's LocalCluster announces its scheduler, workers and dashboard at INFO: shown with
# --verbose only.
CLUSTER_LOGGERS = ("distributed", "dask", "tornado", "bokeh")
# The figures' back ends: fontTools logs each font it subsets into a PDF at INFO ("maxp
# pruned", glyph IDs), matplotlib's font manager its font scores and Pillow its PNG chunks
# at DEBUG; nothing a user acts on, so WARNING even with --verbose.
PLOT_LOGGERS = ("fontTools", "matplotlib", "PIL")


def _within(name: str, loggers: tuple[str, ...]) -> bool:
    return any(name == n or name.startswith(n + ".") for n in loggers)


def library_level(name: str, verbose: bool) -> int | None:
    """The least level shown of logger ``name``: WARNING for the figures' back ends; for
    the storage and cluster libraries WARNING, or with ``verbose`` INFO (never DEBUG, where
    the storage libraries print request headers); None for any other logger."""
    if _within(name, PLOT_LOGGERS):
        return logging.WARNING
    if _within(name, STORAGE_LOGGERS + CLUSTER_LOGGERS):
        return logging.INFO if verbose else logging.WARNING
    return None


def quiet_libraries(verbose: bool) -> None:
    """The libraries' loggers at their ``library_level``; and the same as a filter on the
    root's handlers, since distributed sets its loggers' levels again when imported."""
    for name in STORAGE_LOGGERS + CLUSTER_LOGGERS + PLOT_LOGGERS:
        logging.getLogger(name).setLevel(library_level(name, verbose) or logging.NOTSET)
    for handler in logging.getLogger().handlers:
        for old in [f for f in handler.filters if isinstance(f, _LibraryLevels)]:
            handler.removeFilter(old)
        handler.addFilter(_LibraryLevels(verbose))


class _LibraryLevels(logging.Filter):
    """Drops the libraries' records below their ``library_level``."""

    def __init__(self, verbose: bool) -> None:
        super().__init__()
        self.verbose = verbose

    def filter(self, record: logging.LogRecord) -> bool:
        least = library_level(record.name, self.verbose)
        return least is None or record.levelno >= least


def _usage_error(err: BaseException) -> bool:
    """Whether ``err`` is click's (or typer's own click's) error about the command line."""
    from typer.exceptions import TyperException

    if isinstance(err, TyperException) and hasattr(err, "show"):
        return True
    try:
        import click
    except ImportError:  # typer carries its own click
        return False
    return isinstance(err, click.ClickException)


def _tidy(err: Exception) -> None:
    """Typer's validation says "Value error, 'tpu' is not one of ...": the value's error
    is said without the validator's category."""
    message = getattr(err, "message", None)
    if isinstance(message, str):
        err.message = message.replace("Value error, ", "")  # type: ignore[attr-defined]


# An OSError that no check turned into a PaadError: sysexits.h's EX_IOERR, not 70 (EX_SOFTWARE,
# an internal error), since the file named is at fault, not paad-data.
OS_ERROR_EXIT = 74
INTERRUPTED_EXIT = 130  # 128 + SIGINT, as a shell reports a command killed by Ctrl-C


def os_error_text(err: OSError) -> str:
    """``FILENAME: STRERROR`` (``FILENAME -> FILENAME2`` for a rename), the local copies
    of the command's URLs named by those URLs, no signed URL's query."""
    from paad_data.cli._storage import shown_text

    from paad_data.storage.fs import scrub

    reason = err.strerror or str(err) or type(err).__name__
    names = [str(n) for n in (err.filename, err.filename2) if n is not None]
    text = f"{' -> '.join(names)}: {reason}" if names else reason
    return scrub(shown_text(text))


def run() -> None:
    """Console entry point: run the app, turning library errors into one line."""
    try:
        # Without standalone mode, click returns (not raises) a command's typer.Exit code.
        code = app(prog_name="paad-data", standalone_mode=False)
        if isinstance(code, int) and code:
            sys.exit(code)
    except PaadError as err:
        if _state["debug"]:
            traceback.print_exc()
        from paad_data.cli._storage import shown_text

        from paad_data.storage.fs import scrub

        typer.echo(f"paad-data: error: {scrub(shown_text(str(err)))}", err=True)
        sys.exit(err.exit_code)
    except (KeyboardInterrupt, Interrupted) as err:
        note = ""
        if isinstance(err, Interrupted) and str(err):
            from paad_data.cli._storage import shown_text

            from paad_data.storage.fs import scrub

            note = scrub(shown_text(str(err)))
        typer.echo(f"paad-data: interrupted{'; ' + note if note else ''}", err=True)
        sys.exit(INTERRUPTED_EXIT)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("paad-data: aborted", err=True)
        sys.exit(1)
    except OSError as err:  # a file the checks before the work did not foresee
        if _state["debug"]:
            traceback.print_exc()
        typer.echo(f"paad-data: error: {os_error_text(err)}", err=True)
        sys.exit(OS_ERROR_EXIT)
    except Exception as err:  # click usage errors and the like
        if _usage_error(err):
            _tidy(err)
            err.show()  # type: ignore[attr-defined]
            sys.exit(err.exit_code)  # type: ignore[attr-defined]
        if _state["debug"]:
            traceback.print_exc()
            sys.exit(70)
        typer.echo(f"paad-data: internal error: {type(err).__name__}: {err} "
                   "(rerun with --debug for the traceback)", err=True)
        sys.exit(70)
