"""The shard writer: samples in, one Zarr v3 group out, written in whole chunks.

Zarr's own write path costs about 1 ms and a copy per chunk call (190 MB/s here against
1.4 GB/s for plain files), so whole chunks are encoded with numcodecs' Blosc and written
as the chunk files of the Zarr v3 layout (``<array>/c/<i>/0/...``, the spec's default key
encoding) by a background thread, overlapping decoding. The array metadata and the
group's attributes are written last, as the ``zarr.json`` files zarr itself writes for
this layout (tests compare them), once the sample count is known; zarr reads the result
like any array it wrote (tests check it). Writing a shard does not import zarr.
"""

from __future__ import annotations

import json
import queue
import struct
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from paad_data.errors import DatasetError


@dataclass(frozen=True)
class ArraySpec:
    """One shard array: its name, the shape of one sample, its dtype, and its compressor
    (None: the writer's). ``dtype`` ``VLEN_BYTES``: one variable-length bytes element per
    sample (shape ``()``, Zarr v3 ``variable_length_bytes`` with the ``vlen-bytes``
    codec and no compressor), as the stored camera files of a source dataset."""

    name: str
    sample_shape: tuple[int, ...]
    dtype: str
    compressor: str | None = None


VLEN_BYTES = "variable_length_bytes"
_U32 = struct.Struct("<I")

# The config's compressor names as Blosc (cname, clevel); "none" writes raw bytes.
BLOSC = {"blosc-lz4": ("lz4", 5), "zstd": ("zstd", 3)}


def _numcodec(compressor: str, itemsize: int) -> Any:
    from numcodecs import Blosc

    if compressor == "none":
        return None
    cname, level = BLOSC[compressor]
    shuffle = Blosc.SHUFFLE if itemsize > 1 else Blosc.NOSHUFFLE
    return Blosc(cname=cname, clevel=level, shuffle=shuffle)


class ShardWriter:
    """Append samples, then ``close(attrs)``; ``abort()`` on failure. Not thread-safe."""

    def __init__(
        self, path: Path, specs: list[ArraySpec], chunk_samples: int, compressor: str
    ) -> None:
        self.path = path
        self.specs = {s.name: s for s in specs}
        self.chunk = chunk_samples
        self.compressor = compressor
        self.n = 0
        self._fill = 0
        self._bufs = self._new_buffers()
        self._codecs = {
            s.name: None if s.dtype == VLEN_BYTES
            else _numcodec(s.compressor or compressor, np.dtype(s.dtype).itemsize)
            for s in specs
        }
        self._queue: queue.Queue[tuple[int, dict[str, Any]] | None] = (
            queue.Queue(maxsize=3)
        )
        self._error: BaseException | None = None
        path.mkdir(parents=True, exist_ok=False)
        self._thread = threading.Thread(target=self._run, name="shard-writer", daemon=True)
        self._thread.start()

    def _new_buffers(self) -> dict[str, Any]:
        return {
            s.name: [b""] * self.chunk if s.dtype == VLEN_BYTES
            else np.zeros((self.chunk, *s.sample_shape), dtype=s.dtype)
            for s in self.specs.values()
        }

    def append(self, row: Mapping[str, Any]) -> None:
        """Add one sample: a value for every array (bytes for a ``VLEN_BYTES`` one)."""
        for name, buf in self._bufs.items():
            if isinstance(buf, list):
                value = row[name]
                if not isinstance(value, bytes | bytearray | memoryview):
                    raise TypeError(f"{name}: a variable-length bytes array takes bytes, "
                                    f"not {type(value).__name__}")
                buf[self._fill] = bytes(value)
            else:
                buf[self._fill] = row[name]
        self._fill += 1
        self.n += 1
        if self._fill == self.chunk:
            self._submit()

    def _submit(self) -> None:
        if self._error is not None:
            raise DatasetError(f"{self.path}: writing failed: {self._error}") from self._error
        index = (self.n - 1) // self.chunk
        self._queue.put((index, self._bufs))
        self._bufs = self._new_buffers()
        self._fill = 0

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is not None:
                continue
            try:
                self._write_chunk(*item)
            except BaseException as err:  # reported to the caller by close()
                self._error = err

    def _write_chunk(self, index: int, bufs: dict[str, Any]) -> None:
        for name, buf in bufs.items():
            if isinstance(buf, list):
                payload, ndim = vlen_bytes_chunk(buf), 1
            else:
                codec = self._codecs[name]
                data = np.ascontiguousarray(buf).astype(buf.dtype.newbyteorder("<"), copy=False)
                payload = codec.encode(data) if codec is not None else data.tobytes()
                ndim = data.ndim
            key = "/".join([name, "c", str(index), *(["0"] * (ndim - 1))])
            target = self.path / key
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(payload)

    def flush(self) -> int:
        """Write the last (padded) chunk and wait for every chunk file; returns the sample
        count. The shard is complete once ``write_metadata`` has run too."""
        if self._fill:
            for buf in self._bufs.values():
                # Edge chunks are stored whole, padded with the fill (b"" for bytes).
                buf[self._fill :] = [b""] * (self.chunk - self._fill) if isinstance(
                    buf, list) else 0
            self._submit()
        self._queue.put(None)
        self._thread.join()
        if self._error is not None:
            raise DatasetError(f"{self.path}: writing failed: {self._error}") from self._error
        return self.n

    def close(self, attrs: Mapping[str, Any]) -> int:
        """Flush, write the array metadata and ``attrs``; returns the sample count."""
        n = self.flush()
        write_metadata(self.path, list(self.specs.values()), n, chunk_samples=self.chunk,
                       compressor=self.compressor, attrs=attrs)
        return n

    def abort(self) -> None:
        """Stop the writer thread; the caller removes the half-written folder."""
        if self._thread.is_alive():
            self._error = self._error or RuntimeError("aborted")
            self._queue.put(None)
            self._thread.join()


def vlen_bytes_chunk(items: list[bytes]) -> bytes:
    """One chunk in the ``vlen-bytes`` codec's encoding, as zarr writes it: the item count
    then each item's length (both uint32, little-endian) and bytes."""
    parts = [_U32.pack(len(items))]
    for item in items:
        parts.append(_U32.pack(len(item)))
        parts.append(item)
    return b"".join(parts)


def array_metadata(spec: ArraySpec, n: int, chunk_samples: int, compressor: str
                   ) -> dict[str, Any]:
    """The Zarr v3 ``zarr.json`` of one shard array, as zarr itself writes it for the
    writer's layout (tests compare the two): regular chunks along the first axis, default
    ``/`` keys, fill 0, the bytes codec (little-endian), then blosc or nothing; for
    ``VLEN_BYTES``, fill ``""`` and the ``vlen-bytes`` codec alone."""
    if spec.dtype == VLEN_BYTES:
        return _metadata(spec, n, chunk_samples, VLEN_BYTES, fill="",
                         codecs=[{"name": "vlen-bytes", "configuration": {}}])
    dtype = np.dtype(spec.dtype)
    bytes_codec: dict[str, Any] = {"name": "bytes"}
    if dtype.itemsize > 1:
        bytes_codec["configuration"] = {"endian": "little"}
    codecs = [bytes_codec]
    name = spec.compressor or compressor
    if name != "none":
        cname, level = BLOSC[name]
        codecs.append({"name": "blosc", "configuration": {
            "typesize": dtype.itemsize, "cname": cname, "clevel": level,
            "shuffle": "shuffle" if dtype.itemsize > 1 else "noshuffle", "blocksize": 0}})
    return _metadata(spec, n, chunk_samples, dtype.name, fill=0.0 if dtype.kind == "f" else 0,
                     codecs=codecs)


def _metadata(spec: ArraySpec, n: int, chunk_samples: int, data_type: str, *, fill: Any,
              codecs: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "shape": [n, *spec.sample_shape],
        "data_type": data_type,
        "chunk_grid": {"name": "regular",
                       "configuration": {"chunk_shape": [chunk_samples, *spec.sample_shape]}},
        "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
        "fill_value": fill,
        "codecs": codecs,
        "attributes": {},
        "zarr_format": 3,
        "node_type": "array",
        "storage_transformers": [],
    }


def write_metadata(
    path: Path, specs: list[ArraySpec], n: int, *, chunk_samples: int, compressor: str,
    attrs: Mapping[str, Any],
) -> None:
    """The array metadata of a shard whose ``n`` samples' chunk files are written, and
    its group attributes: written last (the group's ``zarr.json`` the very last), they
    make the shard readable. Written as JSON here: zarr is not needed to write a shard."""
    for spec in specs:
        _write_json(path / spec.name / "zarr.json", array_metadata(spec, n, chunk_samples,
                                                                   compressor))
    _write_json(path / "zarr.json",
                {"attributes": dict(attrs), "zarr_format": 3, "node_type": "group"})


def _write_json(target: Path, data: dict[str, Any]) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(data, indent=2), encoding="utf-8")
