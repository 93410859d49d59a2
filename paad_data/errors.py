"""The exception hierarchy: one base class, one subclass per kind of failure.

Each error's message names the file, topic or value at fault and what to do; the CLI
prints it as one line on stderr and exits with the class's ``exit_code``.
"""

from __future__ import annotations

from collections.abc import Sequence


class PaadError(Exception):
    """Base of every error a user can cause; ``exit_code`` is the CLI's exit status."""

    exit_code = 1


class UsageError(PaadError, ValueError):
    """A command-line argument or option value that cannot be used."""

    exit_code = 2


class ConfigError(PaadError, ValueError):
    """A config file that does not parse or fails its schema."""

    exit_code = 3


class RecordingError(PaadError):
    """A recording that cannot be opened or read."""

    exit_code = 4


class NotARecordingError(RecordingError):
    """A path that is not a ROS1 bag, a ROS2 bag folder or an MCAP file."""

    exit_code = 5


class TruncatedRecordingError(RecordingError):
    """A recording cut short (for example by a dead battery)."""

    exit_code = 6


class TopicError(RecordingError, LookupError):
    """A topic that is missing, misnamed or of an unexpected type."""

    exit_code = 7


class MessageTypeError(RecordingError):
    """A message type with no definition in the recording, schemas/msg or --msg-dir."""

    exit_code = 8


class EmptyRecordingError(RecordingError):
    """A recording that holds no messages, or no usable samples."""

    exit_code = 9


class DatasetError(PaadError):
    """A dataset folder that is missing, incomplete or inconsistent."""

    exit_code = 10


class ChunkError(DatasetError):
    """A shard array's chunk that is missing or does not decode (zarr would read a missing
    one as its fill value). ``index`` is the chunk, ``rows`` the samples it holds
    (start, stop), ``missing`` whether its file is absent, ``detail`` its file's key in
    the array (``c/2/0``) and what is wrong with it; -1, (0, 0), False and "" where the
    error was rebuilt from its message alone (a DataLoader worker's)."""

    index: int = -1
    rows: tuple[int, int] = (0, 0)
    missing: bool = False
    detail: str = ""


class SplitError(PaadError, ValueError):
    """A split request that would leak a day or names a day that does not exist."""

    exit_code = 11


class TrainingError(PaadError):
    """A training or evaluation run that cannot start or continue."""

    exit_code = 12


class MissingExtraError(PaadError, ImportError):
    """An optional dependency that is not installed; the message names the extra."""

    exit_code = 13

    def __init__(self, package: str, extra: str) -> None:
        super().__init__(
            f"{package} is not installed: install it with `pip install 'paad-data[{extra}]'`"
        )


class IncompleteRunError(PaadError):
    """A run in which some items failed while the others completed; the message lists them.

    ``completed`` and ``failed`` hold what the run returned, for the CLI to show.
    """

    exit_code = 14

    def __init__(self, message: str, completed: Sequence[object] = (),
                 failed: Sequence[object] = ()) -> None:
        super().__init__(message)
        self.completed = tuple(completed)
        self.failed = tuple(failed)


class HealthGateError(PaadError):
    """A dataset whose recordings have health findings past their ``fail`` thresholds
    (``paad-data validate --health``, a CI gate; docs/health.md)."""

    exit_code = 15


def caused_by_interrupt(err: BaseException) -> bool:
    """Whether ``err`` is, or was raised from or while handling, a ``KeyboardInterrupt``:
    Ctrl-C inside a library often surfaces as another error (pybind11 turns one during a
    module's import into ``ImportError: initialization failed``, its cause the interrupt)."""
    seen: set[int] = set()
    todo: list[BaseException | None] = [err]
    while todo:
        cur = todo.pop()
        if cur is None or id(cur) in seen:
            continue
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        todo += [cur.__cause__, cur.__context__]
    return False
