"""Per-sample work: decode the chosen camera frame, draw the path image, write the row;
in a thread of the reading process, or in a helper process beside it.

Extraction's reading loop is pure Python and holds the GIL, so threads that decode,
draw and compress in the same process take turns with it. With two or more cores and one
recording per process, ``extract`` runs the per-sample work in a helper process
(``SampleProcess``: ``python -c`` importing this module's ``main``) that writes the
shard's chunk files; the reading process then only reads, aligns and sends each sample's
undecoded inputs. Both ways make the same bytes (``SampleMaker`` does the work in both;
tests compare them).

The helper's protocol: length-prefixed pickles on its stdin (a ``Setup``, then lists of
``Job``, then ``FINISH``), one answer on a pipe of its own when done (a ``Summary``, or
``("error", text)``). End of input before ``FINISH`` means the reading process is gone
or gave up: the helper stops without writing more, and the temporary shard folder it
leaves behind is never complete (no array metadata).
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import struct
import subprocess
import sys
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from paad_data.config import CameraConfig, OutputConfig
from paad_data.errors import DatasetError, PaadError
from paad_data.sample.builder import Job, SampleMaker
from paad_data.store.writer import ArraySpec, ShardWriter, write_metadata

_LEN = struct.Struct("<Q")
FINISH = "finish"
_BATCH = 32  # jobs per message to the helper


@dataclass(frozen=True)
class Summary:
    """What the per-sample work found: rows written, frames that did not decode (in the
    order found), samples dropped because no frame decoded, and damaged frames kept as
    PNG (``SampleMaker.damaged``)."""

    n_written: int
    bad_frames: tuple[int, ...]
    n_damaged: int
    damaged_frames: tuple[tuple[int, str], ...] = ()


@dataclass(frozen=True)
class Setup:
    """The helper's first message: where and how to write, and the projection camera."""

    path: str
    specs: tuple[ArraySpec, ...]
    chunk_samples: int
    compressor: str
    camera: CameraConfig
    output: OutputConfig


def _send(out: IO[bytes], obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    out.write(_LEN.pack(len(data)))
    out.write(data)
    out.flush()


def _receive(src: IO[bytes]) -> Any:
    """The next message, or None at the end of the stream (also a cut one)."""
    head = src.read(_LEN.size)
    if len(head) < _LEN.size:
        return None
    (size,) = _LEN.unpack(head)
    data = src.read(size)
    if len(data) < size:
        return None
    return pickle.loads(data)  # noqa: S301 - from our own parent process, over a pipe


class SampleProcess:
    """The reading process's side of the helper; used as the pass's writer.

    ``submit`` jobs, then ``finish()`` (the Summary) and ``close(attrs)`` (the metadata,
    written here); ``abort()`` on failure. Errors of the helper surface as DatasetError
    naming the shard folder."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.n = 0
        self._setup: Setup | None = None
        self._batch: list[Job] = []
        # Ctrl-C is the reading process's to report (it kills the helper): ignored first
        # thing. The helper imports from this process's sys.path, not its working folder.
        code = ("import signal; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                "import json, sys; sys.path[:] = json.loads(sys.argv[1]); "
                "from paad_data.extraction.helper import main; "
                "main(int(sys.argv[2]), int(sys.argv[3]))")
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 - closed by finish/abort
        read_fd, write_fd = os.pipe()
        try:
            self._proc = subprocess.Popen(  # noqa: S603 - this Python, our own module
                [sys.executable, "-c", code, json.dumps(sys.path), str(write_fd),
                 str(os.getpid())],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._stderr,
                pass_fds=(write_fd,),
            )
        except BaseException:
            os.close(read_fd)
            self._stderr.close()
            raise
        finally:
            os.close(write_fd)
        self._answers = os.fdopen(read_fd, "rb")

    def start(self, specs: list[ArraySpec], chunk_samples: int, compressor: str,
              camera: CameraConfig, output: OutputConfig) -> None:
        self._setup = Setup(str(self.path), tuple(specs), chunk_samples, compressor, camera,
                            output)
        self._write(self._setup)

    def submit(self, job: Job) -> None:
        self._batch.append(job)
        if len(self._batch) >= _BATCH:
            self._write(self._batch)
            self._batch = []

    def finish(self) -> Summary:
        """Send what is left, wait for the helper's chunk files, return its Summary."""
        if self._batch:
            self._write(self._batch)
            self._batch = []
        self._write(FINISH)
        assert self._proc.stdin is not None
        self._proc.stdin.close()
        answer = self._answer()
        self._answers.close()
        if not isinstance(answer, Summary):
            raise self._failed(answer)
        self._proc.wait()
        self._stderr.close()
        self.n = answer.n_written
        return answer

    def close(self, attrs: Mapping[str, Any]) -> int:
        """The array metadata and attributes, once ``finish`` returned: the shard is whole."""
        assert self._setup is not None
        write_metadata(self.path, list(self._setup.specs), self.n,
                       chunk_samples=self._setup.chunk_samples,
                       compressor=self._setup.compressor, attrs=attrs)
        return self.n

    def abort(self) -> None:
        """Stop the helper at once; the caller removes the half-written folder."""
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()
        self._answers.close()
        self._stderr.close()
        if self._proc.stdin is not None and not self._proc.stdin.closed:
            with contextlib.suppress(OSError):  # a broken pipe: nothing left to flush
                self._proc.stdin.close()

    def _write(self, obj: Any) -> None:
        assert self._proc.stdin is not None
        try:
            _send(self._proc.stdin, obj)
        except OSError as err:  # the helper is gone: its answer says why, if it sent one
            raise self._failed(self._answer()) from err

    def _answer(self) -> Any:
        try:
            return _receive(self._answers)
        except Exception as err:  # a cut or garbled answer: the helper died while writing it
            return ("error", f"unreadable answer ({err})")

    def _failed(self, answer: Any) -> DatasetError:
        if isinstance(answer, tuple) and len(answer) == 3 and answer[0] == "error":
            _, text, whole = answer  # whole: a PaadError's message, which names its file
            return DatasetError(text if whole else f"{self.path}: writing failed: {text}")
        code = self._proc.wait()
        said = ""
        with contextlib.suppress(OSError, ValueError):
            self._stderr.seek(0, os.SEEK_END)
            self._stderr.seek(max(0, self._stderr.tell() - 600))
            said = one_line(self._stderr.read().decode("utf-8", "replace"), 600)
        return DatasetError(f"{self.path}: writing failed: the sample process ended with exit "
                            f"code {code} before finishing" + (f" ({said})" if said else ""))


def one_line(text: str, limit: int = 1000) -> str:
    """``text`` with its whitespace runs (newlines too) collapsed, cut to ``limit``."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def _die_with(parent_pid: int) -> None:
    """Be killed when the reading process dies (Linux), so that a killed extraction leaves
    no helper writing on into the temporary folder that the next run clears."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        pr_set_pdeathsig = 1
        ctypes.CDLL(None).prctl(pr_set_pdeathsig, int(signal.SIGKILL))
    if os.getppid() != parent_pid:  # it died before that took effect
        raise SystemExit(0)


def main(answer_fd: int, parent_pid: int) -> None:
    """The helper process: jobs from stdin to chunk files; the Summary to ``answer_fd``."""
    _die_with(parent_pid)
    src = sys.stdin.buffer
    with os.fdopen(answer_fd, "wb") as answers:
        try:
            summary = _serve(src)
        except BaseException as err:  # reported to the reading process, which raises it
            whole = isinstance(err, PaadError)
            text = str(err) if whole else f"{type(err).__name__}: {err}"
            _send(answers, ("error", one_line(text), whole))  # short: the pipe never fills
            raise SystemExit(1) from None
        if summary is not None:
            _send(answers, summary)


def _serve(src: IO[bytes]) -> Summary | None:
    setup = _receive(src)
    if not isinstance(setup, Setup):
        return None
    writer = ShardWriter(Path(setup.path), list(setup.specs), setup.chunk_samples,
                         setup.compressor)
    maker = SampleMaker(setup.camera, setup.output)
    bad: list[int] = []
    damaged = 0
    try:
        while True:
            message = _receive(src)
            if message is None:  # the reading process is gone, or gave up: stop here
                writer.abort()
                return None
            if message == FINISH:
                break
            for job in message:
                row, newly_bad = maker.make(job)
                bad.extend(newly_bad)
                if row is None:
                    damaged += 1
                else:
                    writer.append(row)
        n = writer.flush()
    except BaseException:
        writer.abort()
        raise
    return Summary(n, tuple(bad), damaged, tuple(maker.damaged))
