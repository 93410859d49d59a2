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

from paad_data.errors import DatasetError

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
    chunk file is the fill value, as zarr reads it.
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

    def read(self, index: int) -> np.ndarray:
        """Chunk ``index``, cut to the array's length (a view of the decoded chunk)."""
        stop = min((index + 1) * self.chunk_len, self.shape[0]) - index * self.chunk_len
        key = self.folder.joinpath("c", str(index), *(["0"] * (len(self.shape) - 1)))
        try:
            payload = key.read_bytes()
        except FileNotFoundError:
            if self.vlen:
                empty = np.empty(stop, dtype=object)
                empty[:] = [b""] * stop
                return empty
            return np.full((stop, *self.chunk_shape[1:]), self.fill, dtype=self.dtype)
        except OSError as err:
            raise DatasetError(f"{key}: unreadable chunk file: {err}") from err
        try:
            return self._decode(payload)[:stop]
        except (RuntimeError, ValueError) as err:
            raise DatasetError(f"{key}: damaged chunk file ({err}); rerun `paad-data "
                               "extract --force` for this recording") from err

    def _decode(self, payload: bytes) -> np.ndarray:
        """One whole chunk from its file's bytes; ValueError where the size is wrong."""
        if self.vlen:
            return vlen_bytes_items(payload, self.chunk_len)
        out = np.empty(self.chunk_shape, dtype=self.dtype)
        if self._blosc:
            from numcodecs.blosc import decompress

            # The blosc header: decoded bytes at offset 4, stored bytes at 12 (little-endian).
            size = int.from_bytes(payload[4:8], "little")
            stored = int.from_bytes(payload[12:16], "little")
            if size != out.nbytes or stored != len(payload):
                raise ValueError(f"a frame of {size} bytes in {stored}, expected "
                                 f"{out.nbytes} in {len(payload)}")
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
