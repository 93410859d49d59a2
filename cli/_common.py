"""Helpers shared by the command modules (console, progress)."""

from __future__ import annotations

from rich.console import Console, ConsoleDimensions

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
