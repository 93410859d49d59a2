"""A shard array's chunk files, read and decoded without zarr (the shard writer's layout).

Zarr's per-access path costs about a millisecond and a copy; the training loader and the
index read the writer's chunk files directly, and fall back to zarr for any other layout.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from paad_data.errors import ChunkError

_DTYPES = frozenset({"bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32",
                     "uint64", "float32", "float64"})
_FILL_WORDS = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


class ChunkFiles:
    """One shard array's chunk files, read and decoded without zarr's per-access path.

    Only the layout the shard writer writes (Zarr v3, regular chunks along the first axis,
    ``/``-separated default keys, the bytes codec little-endian, then blosc or nothing; or
    a one-dimensional ``variable_length_bytes`` array with the ``vlen-bytes`` codec alone,
    read as an object array of ``bytes``);
    ``open`` returns None for anything else, and the caller reads through zarr. A missing
    or undecodable chunk file is a ``ChunkError`` naming the shard, array, chunk and rows
    (zarr would read a missing one as the fill value; the shard writer writes every chunk).
    """

    def __init__(self, folder: Path, *, shape: tuple[int, ...], chunks: tuple[int, ...],
                 dtype: np.dtype[Any], fill: float, blosc: bool, vlen: bool = False) -> None:
        self.folder = folder
        self.shape = shape
        self.chunk_shape = chunks
        self.chunk_len = chunks[0]
        self.dtype = dtype
        self.fill = fill
        self._blosc = blosc
        self.vlen = vlen

    @classmethod
    def open(cls, folder: Path) -> ChunkFiles | None:
        """Read ``folder/zarr.json``; None where the array is not in the writer's layout."""
        try:
            meta = json.loads((folder / "zarr.json").read_text())
            return cls._from_meta(folder, meta)
        except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError):
            return None

    @classmethod
    def _from_meta(cls, folder: Path, meta: dict[str, Any]) -> ChunkFiles | None:
        shape = tuple(int(v) for v in meta["shape"])
        grid, keys = meta["chunk_grid"], meta["chunk_key_encoding"]
        chunks = tuple(int(v) for v in grid["configuration"]["chunk_shape"])
        codecs = [c["name"] for c in meta["codecs"]]
        endian = meta["codecs"][0].get("configuration", {}).get("endian", "little")
        fill = _FILL_WORDS.get(meta["fill_value"], meta["fill_value"])
        if meta["data_type"] == "variable_length_bytes":
            if (meta.get("zarr_format") != 3 or meta.get("node_type") != "array"
                    or meta.get("storage_transformers") or grid["name"] != "regular"
                    or keys["name"] != "default"
                    or keys.get("configuration", {}).get("separator", "/") != "/"
                    or len(shape) != 1 or chunks[1:] or codecs != ["vlen-bytes"]
                    or fill != "" or chunks[0] < 1):
                return None
            return cls(folder, shape=shape, chunks=chunks, dtype=np.dtype(object), fill=0,
                       blosc=False, vlen=True)
        if (meta.get("zarr_format") != 3 or meta.get("node_type") != "array"
                or meta.get("storage_transformers") or grid["name"] != "regular"
                or keys["name"] != "default"
                or keys.get("configuration", {}).get("separator", "/") != "/"
                or meta["data_type"] not in _DTYPES or len(shape) != len(chunks)
                or not shape or chunks[1:] != shape[1:] or chunks[0] < 1
                or codecs not in (["bytes"], ["bytes", "blosc"]) or endian != "little"
                or not isinstance(fill, (int, float))):  # bool is an int
            return None
        return cls(folder, shape=shape, chunks=chunks, dtype=np.dtype(meta["data_type"]),
                   fill=fill, blosc=len(codecs) == 2)

    @property
    def count(self) -> int:
        """The number of chunks along the first axis."""
        return -(-self.shape[0] // self.chunk_len)

    def key(self, index: int) -> str:
        """Chunk ``index``'s file, relative to the array's folder (``c/3/0/0``)."""
        return "/".join(["c", str(index), *(["0"] * (len(self.shape) - 1))])

    def read(self, index: int) -> np.ndarray:
        """Chunk ``index``, cut to the array's length (a view of the decoded chunk); a
        ``ChunkError`` where its file is missing or does not decode."""
        rows = chunk_rows(index, self.chunk_len, self.shape[0])
        key = self.key(index)
        try:
            payload = self.folder.joinpath(key).read_bytes()
        except FileNotFoundError:
            raise chunk_error(self.folder, index, rows, key, None) from None
        except OSError as err:
            raise chunk_error(self.folder, index, rows, key,
                              f"unreadable: {err.strerror or err}") from err
        try:
            return self._decode(payload)[: rows[1] - rows[0]]
        except (RuntimeError, ValueError) as err:
            raise chunk_error(self.folder, index, rows, key, str(err)) from err

    def _decode(self, payload: bytes) -> np.ndarray:
        """One whole chunk from its file's bytes; ValueError where the size is wrong."""
        if self.vlen:
            return vlen_bytes_items(payload, self.chunk_len)
        out = np.empty(self.chunk_shape, dtype=self.dtype)
        if self._blosc:
            from numcodecs.blosc import decompress

            # The blosc header: decoded bytes at offset 4, stored bytes at 12 (little-endian).
            # Blosc itself decodes a frame cut by a few bytes without a word.
            if len(payload) < 16:
                raise ValueError(f"{len(payload)} bytes, shorter than a Blosc header")
            size = int.from_bytes(payload[4:8], "little")
            stored = int.from_bytes(payload[12:16], "little")
            if stored != len(payload):
                raise ValueError(f"{len(payload)} bytes of a {stored}-byte Blosc frame")
            if size != out.nbytes:
                raise ValueError(f"a Blosc frame of {size} bytes decoded, expected "
                                 f"{out.nbytes}")
            decompress(payload, out)
            return out
        if len(payload) != out.nbytes:
            raise ValueError(f"{len(payload)} bytes, expected {out.nbytes}")
        return np.frombuffer(payload, dtype=self.dtype).reshape(self.chunk_shape)


def vlen_bytes_items(payload: bytes, expected: int) -> np.ndarray:
    """A ``vlen-bytes`` chunk's items as an object array of ``bytes`` (views would pin the
    whole chunk); ValueError where the encoding is cut or its count is not ``expected``."""
    view = memoryview(payload)
    if len(view) < 4:
        raise ValueError(f"{len(view)} bytes, too short for a vlen-bytes chunk")
    count = int.from_bytes(view[:4], "little")
    if count != expected:
        raise ValueError(f"{count} items, expected {expected}")
    out = np.empty(count, dtype=object)
    pos = 4
    for k in range(count):
        size = int.from_bytes(view[pos : pos + 4], "little")
        end = pos + 4 + size
        if end > len(view):
            raise ValueError(f"item {k} runs past the end of the chunk")
        out[k] = bytes(view[pos + 4 : end])
        pos = end
    if pos != len(view):
        raise ValueError(f"{len(view) - pos} bytes after the last item")
    return out


def chunk_rows(index: int, chunk_len: int, n: int) -> tuple[int, int]:
    """The rows (start, stop) that chunk ``index`` holds of an array of ``n`` samples."""
    start = index * chunk_len
    return start, min(start + chunk_len, n)


def chunk_error(array: Path, index: int, rows: tuple[int, int], key: str,
                why: str | None) -> ChunkError:
    """The error for chunk ``index`` (file ``key``) of the shard array whose folder is
    ``array``: missing where ``why`` is None, else undecodable for that reason."""
    file = f"{array.name}/{key}"
    what = (f"no chunk file {file} (zarr would read its rows as the fill value)"
            if why is None else f"{file} does not decode ({why})")
    err = ChunkError(f"{array.parent}: array {array.name}: chunk {index} (rows {rows[0]}-"
                     f"{rows[1] - 1}): {what}; `paad-data validate` lists every damaged "
                     "chunk, `paad-data extract --force` rewrites the shard from its "
                     "recording")
    err.index, err.rows, err.missing = index, rows, why is None
    err.detail = key if why is None else f"{key}: {why}"
    return err
