"""Helpers shared by the command modules (consoles, progress bars)."""

from __future__ import annotations

from typing import Any

from rich.console import Console, ConsoleDimensions
from rich.progress import Progress

# Where output is not a terminal (a pipe, a file), tables and lines are as wide as they
# are: rich would otherwise cut them to 80 columns (or the COLUMNS of the shell), eliding
# topic names with "…" and dropping columns, and what is copied from a log is incomplete.
PIPED_WIDTH = 10_000


class _Console(Console):
    """rich's Console, at the content's width where it does not write to a terminal."""

    @property
    def size(self) -> ConsoleDimensions:
        size = super().size
        if self._width is None and not self.is_terminal:
            return ConsoleDimensions(PIPED_WIDTH, size.height)
        return size

    @size.setter
    def size(self, new_size: tuple[int, int]) -> None:
        self._width, self._height = new_size


console = _Console(stderr=False)
err_console = _Console(stderr=True)


def bars(*columns: Any, transient: bool = True) -> Progress:
    """rich's progress display on stderr, gone if the command fails (its error line is then
    stderr's only line) and, where stderr is not a terminal, without the empty line that
    rich prints after a display it left no trace of. ``transient``: cleared at the end of
    a run that succeeds too."""
    return _Bars(*columns, console=err_console, transient=transient)


class _Bars(Progress):
    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            self.live.transient = True
        self.stop()

    def stop(self) -> None:
        if self.disable:
            return
        self.live.stop()
        if not self.live.transient and not self.console.is_interactive:
            self.console.print()  # rich's line end after the display's last render
