"""Camera frames as a dataset stores them, and the one place that decodes them.

A shard's ``image`` array is either

- ``"raw"`` (datasets before format 3, or ``output.image = "raw"``): ``(N, H, W, 3)``
  uint8 RGB, the frame decoded at extraction; or
- ``"source"`` (the default since format 3): a Zarr v3 variable-length bytes array of
  shape ``(N,)``, one JPEG or PNG file per sample: the recording's own bytes where the
  frame was a JPEG/PNG at the output size, else the frame encoded once
  (``output.image_reencode``, JPEG at ``output.jpeg_quality``).

``decode_frames`` turns either into ``(n, H, W, 3)`` uint8 RGB, with the pixels of the
decoder extraction used before (cv2, BGR to RGB; plain JPEGs by simplejpeg, the same
libjpeg-turbo decode without the BGR pass, tested to give the same pixels), so a source
dataset gives the loader the same pixels a raw one did. Every reader of frames (the
training loader, preview, the card, export-paad, validate) decodes here.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

U8 = npt.NDArray[np.uint8]
SOURCE = "source"
RAW = "raw"
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (baseline, extended, progressive, lossless, ... not DHT,
# JPG or DAC), which carry the frame's height and width.
_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE,
                  0xCF})
_NO_LENGTH = frozenset({0x01, *range(0xD0, 0xD9)})  # TEM, RSTn, SOI: markers without a length


def image_kind(array: Any) -> str:
    """``"source"`` for a variable-length bytes image array, ``"raw"`` for uint8 pixels."""
    dtype = getattr(array, "dtype", None)
    return RAW if dtype is not None and np.dtype(dtype) == np.uint8 else SOURCE


def frame_size(data: bytes | memoryview) -> tuple[int, int] | None:
    """``(width, height)`` read from a JPEG's start-of-frame or a PNG's IHDR; None for
    anything else (including a JPEG whose headers are cut off)."""
    head = bytes(data[:32]) if len(data) >= 24 else b""
    if head.startswith(_PNG_MAGIC) and head[12:16] == b"IHDR":
        width, height = struct.unpack(">II", head[16:24])
        return int(width), int(height)
    return _jpeg_size(data)


def _jpeg_size(data: bytes | memoryview) -> tuple[int, int] | None:
    view = memoryview(data)
    if len(view) < 4 or view[0] != 0xFF or view[1] != 0xD8:
        return None
    # A second SOI is read as a segment with a length here, as it always was (such a file
    # does not decode either way).
    for pos, marker, _ in _jpeg_headers(view, no_length=_NO_LENGTH - {0xD8}):
        if marker in _SOF:
            if pos + 9 > len(view):
                return None
            height = (view[pos + 5] << 8) | view[pos + 6]
            width = (view[pos + 7] << 8) | view[pos + 8]
            return int(width), int(height)
        if marker == 0xDA:  # scan data before any SOF
            return None
    return None


def _jpeg_headers(view: memoryview, no_length: frozenset[int] = _NO_LENGTH
                  ) -> Iterator[tuple[int, int, int]]:
    """``(offset, marker, length)`` of each segment of a JPEG's header that has a length,
    after its SOI, the first scan's SOS being the last; it stops early (without an SOS) at
    an end of image, a length under 2 or bytes that are no marker."""
    pos = 2
    while pos + 4 <= len(view):
        if view[pos] != 0xFF:
            return
        marker = view[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in no_length:
            pos += 2
            continue
        if marker == 0xD9:  # end of image
            return
        length = (view[pos + 2] << 8) | view[pos + 3]
        yield pos, marker, length
        if marker == 0xDA or length < 2:
            return
        pos += 2 + length


def cv2_frame_flags() -> int:
    """How cv2 decodes a camera frame: colour (BGR), an EXIF orientation ignored. Frames
    are kept in the sensor's geometry, which the path projection models, as cv_bridge
    keeps them (its ``IMREAD_UNCHANGED`` ignores the orientation too); simplejpeg, which
    decodes most frames, never applies it."""
    import cv2

    return int(cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)


def frame_decodes(data: bytes | memoryview) -> bool:
    """Whether cv2 decodes the JPEG or PNG: decoded at 1/8 scale, which walks the whole
    compressed stream (so it refuses what the full decode refuses; tested) at a fraction
    of the full decode's cost (docs/performance.md)."""
    import cv2

    buf = np.frombuffer(data, dtype=np.uint8)
    return bool(buf.size) and cv2.imdecode(buf, cv2.IMREAD_REDUCED_COLOR_8) is not None


def jpeg_warning(data: bytes | memoryview) -> str | None:
    """libjpeg's warning for a JPEG that decodes with one: a damaged but readable frame
    (a corrupt or cut data segment, extraneous bytes; libjpeg fills what is missing with
    grey), which cv2 decodes while libjpeg prints ``Corrupt JPEG data: ...`` on stderr.

    ``""``: a JPEG that decodes without a warning; None: undetermined (not a JPEG, a JPEG
    simplejpeg does not decode at all, such as CMYK, or no simplejpeg), cv2 decides.
    Checked at 1/8 scale, which walks the whole stream as the full decode does: among
    4,000 mutated frames that cv2 decodes, libjpeg printed exactly for those that this
    finds a warning in (tests/store/test_frames.py repeats the comparison on fewer)."""
    sj = _simplejpeg()
    buf = np.frombuffer(data, dtype=np.uint8)
    if not sj or len(buf) < 4 or buf[0] != 0xFF or buf[1] != 0xD8:
        return None
    small = {"min_factor": 8, "min_height": 1, "min_width": 1}
    try:
        sj.decode_jpeg(buf, strict=True, **small)
    except Exception as strict:  # a warning, or an error: the lenient decode tells which
        try:
            sj.decode_jpeg(buf, strict=False, **small)
        except Exception:
            return None
        return str(strict) or type(strict).__name__
    return ""


def encode_frame(rgb: U8, reencode: str = "jpeg", quality: int = 95) -> bytes:
    """One RGB frame as a JPEG (at ``quality``) or PNG file, the way a frame that had to
    change (resized, a raw Image) is stored in a source dataset."""
    import cv2

    bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    if reencode == "png":
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("cv2 could not encode the frame")
    return bytes(buf.tobytes())


def decode_frame(data: bytes | memoryview, out: U8 | None = None, *,
                 flip: bool = False, forked: bool = False) -> U8:
    """One stored frame as RGB uint8 (into ``out`` where given), mirrored left-right with
    ``flip``. ValueError where it does not decode. ``forked`` (a forked DataLoader worker):
    the mirror by numpy, not by cv2, whose thread pool can deadlock in a forked child
    (``cv2.imdecode`` itself runs on the calling thread).

    A plain JPEG is decoded by simplejpeg straight into ``out`` (libjpeg-turbo, as in cv2,
    with the same integer DCT and upsampling, asked for RGB: the same pixels, tested, with
    neither cv2's copy of the frame nor its BGR to RGB pass); cv2 decodes everything else
    (PNG, anything simplejpeg refuses or warns
    about, or where simplejpeg is not installed), and decides what does not decode."""
    rgb = _simple_jpeg(np.frombuffer(data, dtype=np.uint8), None if flip else out)
    if rgb is not None:
        if not flip:
            return rgb
        return _mirrored(rgb, out, forked)
    return _cv2_frame(data, out, flip=flip, forked=forked)


def _mirrored(rgb: U8, out: U8 | None, forked: bool) -> U8:
    if out is not None and out.shape != rgb.shape:
        raise ValueError(f"a stored frame of {rgb.shape[1]} x {rgb.shape[0]}, expected "
                         f"{out.shape[1]} x {out.shape[0]}")
    if forked:
        if out is None:
            return np.ascontiguousarray(rgb[:, ::-1])
        out[...] = rgb[:, ::-1]
        return out
    import cv2

    if out is None:
        return np.asarray(cv2.flip(rgb, 1), dtype=np.uint8)
    cv2.flip(rgb, 1, dst=out)
    return out


def _cv2_frame(data: bytes | memoryview, out: U8 | None, *, flip: bool, forked: bool
               ) -> U8:
    """``decode_frame`` by cv2 (BGR, then to RGB), the decoder extraction uses."""
    import cv2

    buf = np.frombuffer(data, dtype=np.uint8)
    bgr: Any = cv2.imdecode(buf, cv2_frame_flags()) if buf.size else None
    if bgr is None:
        raise ValueError("the stored frame does not decode")
    if out is not None and out.shape != bgr.shape:
        raise ValueError(f"a stored frame of {bgr.shape[1]} x {bgr.shape[0]}, expected "
                         f"{out.shape[1]} x {out.shape[0]}")
    if forked:
        rgb = bgr[:, ::-1, ::-1] if flip else bgr[:, :, ::-1]
        if out is None:
            return np.ascontiguousarray(rgb)
        out[...] = rgb
        return out
    if flip:
        bgr = cv2.flip(bgr, 1)
    if out is None:
        return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)
    cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB, dst=out)
    return out


_SIMPLEJPEG: Any = None  # the module once imported; False where it is not installed


@functools.cache
def _import_simplejpeg() -> Any:
    try:
        import simplejpeg
    except ImportError:  # pragma: no cover - a dependency; cv2 decodes without it
        return False
    return simplejpeg


def _simplejpeg() -> Any:
    """simplejpeg, imported on first use (False where it is not installed; a test sets
    ``_SIMPLEJPEG = False`` to decode with cv2 alone)."""
    return _import_simplejpeg() if _SIMPLEJPEG is None else _SIMPLEJPEG


def _simple_jpeg(data: U8, out: U8 | None) -> U8 | None:
    """The frame (``data``: its file's bytes, 1-D) decoded by simplejpeg (into ``out``
    where given), or None: not a JPEG, a warning or error (``strict``), a frame of another
    size than ``out``, or no simplejpeg. simplejpeg ignores an EXIF orientation, as cv2
    does here (``cv2_frame_flags``). None
    leaves the frame to cv2, which then gives what it gave before for that file (``out``
    may have been written to in between)."""
    sj = _simplejpeg()
    if not sj or len(data) < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return None
    try:
        rgb: U8 = sj.decode_jpeg(data, colorspace="RGB", strict=True, buffer=out)
    except Exception:  # anything simplejpeg refuses or warns about, cv2 decides
        return None
    if out is not None and rgb.shape != out.shape:
        return None
    return out if out is not None else rgb


def decode_frames(chunk: Any, rows: Sequence[int] | npt.NDArray[np.integer[Any]] | None = None,
                  ) -> U8:
    """Frames as ``(n, H, W, 3)`` uint8 RGB: a raw chunk as it is (its ``rows``), or the
    stored files of a source chunk (a sequence or object array of bytes) decoded."""
    if isinstance(chunk, np.ndarray) and chunk.dtype == np.uint8:
        return chunk if rows is None else chunk[np.asarray(rows, dtype=np.int64)]
    items = list(chunk) if rows is None else [chunk[int(r)] for r in rows]
    if not items:
        from paad_data import names

        return np.zeros((0, names.IMAGE_H, names.IMAGE_W, 3), np.uint8)
    first = decode_frame(items[0])
    out = np.empty((len(items), *first.shape), np.uint8)
    out[0] = first
    for k, item in enumerate(items[1:], start=1):
        decode_frame(item, out[k])
    return out


def frame_of(stored: Any) -> U8:
    """One sample of an ``image`` array (pixels, or a stored file) as RGB uint8."""
    if isinstance(stored, np.ndarray) and stored.dtype == np.uint8:
        return stored
    if isinstance(stored, np.ndarray):  # a 0-d object array from zarr
        stored = stored.item()
    return decode_frame(stored)


def frame_at(stored: Any, shard: Any, row: int) -> U8:
    """``frame_of`` for sample ``row`` of ``shard`` (its folder): a DatasetError naming
    both where the stored frame does not decode."""
    try:
        return frame_of(stored)
    except ValueError as err:
        raise damaged_frame(shard, row, err) from None


def damaged_frame(shard: Any, row: int, err: Exception) -> Exception:
    """The error for a stored frame of ``shard`` at ``row`` that does not decode."""
    from paad_data.errors import DatasetError

    return DatasetError(f"{shard}: row {row}: {err}; `paad-data validate` lists every "
                        "damaged frame, `paad-data extract --force` rewrites the shard "
                        "from its recording")
