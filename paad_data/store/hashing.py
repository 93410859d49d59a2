"""The sha256 of a recording, block by block: started on a background thread while the
recording is extracted, finished by the caller once the pass is done."""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import threading
from pathlib import Path
from typing import BinaryIO

from paad_data.errors import RecordingError

BLOCK_BYTES = 1 << 22


class RecordingHash:
    """sha256 of a recording file, or of a folder's files (relative names and contents).

    ``start_background`` hashes on a thread (at the lowest priority with ``low_priority``:
    Linux threads have their own, so the hash takes a core the extraction leaves idle
    instead of taking turns with it); ``hexdigest`` stops that thread after its current
    block and hashes the rest in the calling thread, at its priority, so a starved
    background thread never holds the caller up. Only one thread hashes at a time.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._digest = hashlib.sha256()
        self._files = [path] if path.is_file() else sorted(
            p for p in path.rglob("*") if p.is_file())
        self._next = 0
        self._src: BinaryIO | None = None
        self._handover = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: OSError | None = None

    def _step(self) -> bool:
        """Hash one more block (or open the next file); False when every byte is hashed."""
        if self._src is None:
            if self._next >= len(self._files):
                return False
            file = self._files[self._next]
            self._next += 1
            if self.path.is_dir():
                self._digest.update(file.relative_to(self.path).as_posix().encode() + b"\0")
            self._src = file.open("rb")
        block = self._src.read(BLOCK_BYTES)
        if block:
            self._digest.update(block)
        else:
            self._src.close()
            self._src = None
        return True

    def start_background(self, *, low_priority: bool = False) -> None:
        def run() -> None:
            if low_priority and sys.platform.startswith("linux"):
                with contextlib.suppress(OSError):
                    os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
            try:
                while not self._handover.is_set() and self._step():
                    pass
            except OSError as err:  # raised by hexdigest, in the caller
                self._error = err

        self._thread = threading.Thread(target=run, name="sha256", daemon=True)
        self._thread.start()

    def _stop_background(self) -> None:
        self._handover.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def hexdigest(self) -> str:
        """The digest, once every byte is hashed (here, for what the thread left)."""
        self._stop_background()
        try:
            if self._error is not None:
                raise self._error
            while self._step():
                pass
        except OSError as err:
            self.cancel()
            raise RecordingError(f"{self.path}: cannot read it to hash it: {err}") from err
        return self._digest.hexdigest()

    def cancel(self) -> None:
        """Stop hashing (a failed extraction does not read on in the background)."""
        self._stop_background()
        if self._src is not None:
            self._src.close()
            self._src = None


def recording_sha256(path: Path) -> str:
    """sha256 of a recording file, or of a folder's files (relative names and contents)."""
    return RecordingHash(path).hexdigest()
