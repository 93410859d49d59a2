"""Stored camera frames: the size read from headers, the cheap decode check against the
full decode on damaged JPEGs, the one decode, and what SampleMaker stores."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from paad_data.config import CameraConfig, OutputConfig
from paad_data.sample.builder import Job, RawFrame, SampleMaker
from paad_data.sample.decode import decode_compressed
from paad_data.store.frames import (
    decode_frame,
    decode_frames,
    encode_frame,
    frame_decodes,
    frame_of,
    frame_size,
)


def _picture(seed: int, h: int = 240, w: int = 320) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (h // 8, w // 8, 3), dtype=np.uint8)
    big = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    noisy = big.astype(np.int16) + rng.integers(-20, 20, big.shape)
    return np.clip(noisy, 0, 255).astype(np.uint8)


def _jpeg(seed: int, h: int = 240, w: int = 320, quality: int = 90) -> bytes:
    ok, buf = cv2.imencode(".jpg", _picture(seed, h, w), [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


def _png(seed: int, h: int = 240, w: int = 320) -> bytes:
    ok, buf = cv2.imencode(".png", _picture(seed, h, w))
    assert ok
    return buf.tobytes()


def _full_decodes(data: bytes) -> bool:
    buf = np.frombuffer(data, np.uint8)
    return bool(buf.size) and cv2.imdecode(buf, cv2.IMREAD_COLOR) is not None


def test_frame_size_from_the_headers() -> None:
    assert frame_size(_jpeg(0)) == (320, 240)
    assert frame_size(_jpeg(1, 480, 640)) == (640, 480)
    assert frame_size(_png(2, 120, 160)) == (160, 120)
    ok, prog = cv2.imencode(".jpg", _picture(3), [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])
    assert ok and frame_size(prog.tobytes()) == (320, 240)
    assert frame_size(b"") is None
    assert frame_size(b"not an image at all, just some bytes") is None
    assert frame_size(_jpeg(4)[:100]) is None or frame_size(_jpeg(4)[:100]) == (320, 240)
    assert frame_size(_jpeg(4)[:10]) is None


def test_the_reduced_decode_refuses_what_the_full_decode_refuses() -> None:
    """Truncated and corrupted JPEGs and PNGs: the 1/8-scale check agrees with the full
    decode on every one (and the full decode refuses many of them)."""
    rng = np.random.default_rng(0)
    cases: list[bytes] = []
    for seed in range(6):
        for data in (_jpeg(seed), _png(seed)):
            n = len(data)
            cases += [data[:cut] for cut in (*range(0, 700, 23), *rng.integers(700, n, 12))]
            for _ in range(25):
                damaged = bytearray(data)
                at = int(rng.integers(0, n))
                damaged[at] = int(rng.integers(0, 256))
                cases.append(bytes(damaged))
            for _ in range(8):
                damaged = bytearray(data)
                at = int(rng.integers(0, n - 64))
                damaged[at : at + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
                cases.append(bytes(damaged))
    refused = 0
    for data in cases:
        full = _full_decodes(data)
        assert frame_decodes(data) == full
        refused += not full
    assert refused > len(cases) // 4


def test_decode_is_extractions_decoder() -> None:
    data = _jpeg(5)
    want = decode_compressed(data, 320, 240)
    assert want is not None
    assert np.array_equal(decode_frame(data), want)
    assert np.array_equal(decode_frame(data, flip=True), want[:, ::-1])
    for flip in (False, True):  # a forked worker's numpy path gives the same pixels
        assert np.array_equal(decode_frame(data, flip=flip, forked=True),
                              decode_frame(data, flip=flip))
    out = np.empty((240, 320, 3), np.uint8)
    assert decode_frame(data, out) is out and np.array_equal(out, want)
    stored = np.empty(2, dtype=object)
    stored[:] = [data, _png(6)]
    both = decode_frames(stored)
    assert both.shape == (2, 240, 320, 3) and np.array_equal(both[0], want)
    assert np.array_equal(decode_frames(stored, [1])[0], decode_compressed(_png(6), 320, 240))
    raw = np.stack([want, want])
    assert decode_frames(raw) is raw and np.array_equal(frame_of(raw[0]), want)
    assert np.array_equal(frame_of(np.array(data, dtype=object)), want)
    with pytest.raises(ValueError, match="does not decode"):
        decode_frame(data[:50])
    with pytest.raises(ValueError, match="expected"):
        decode_frame(_jpeg(7, 120, 160), out)


def _job(*frames: object) -> Job:
    plan = np.full((9, 2), np.nan, np.float32)
    plan[:2] = [[1.0, 0.0], [2.0, 0.1]]
    return Job(0, np.zeros(10, np.uint8), tuple((t, f) for t, f in enumerate(frames)), plan,
               np.ones(1081, np.float32))


def test_source_frames_are_stored_bit_for_bit() -> None:
    data = _jpeg(8)
    row, bad = SampleMaker(CameraConfig(), OutputConfig()).make(_job(data))
    assert row is not None and not bad
    assert row["image"] == data  # the source bytes, not re-encoded
    png = _png(9)
    row, _ = SampleMaker(CameraConfig(), OutputConfig()).make(_job(memoryview(png)))
    assert row is not None and row["image"] == png
    raw_row, _ = SampleMaker(CameraConfig(), OutputConfig(image="raw")).make(_job(data))
    assert raw_row is not None
    assert np.array_equal(raw_row["image"], decode_compressed(data, 320, 240))
    assert np.array_equal(decode_frame(row["image"]), decode_compressed(png, 320, 240))


@pytest.mark.parametrize("reencode", ["jpeg", "png"])
def test_resized_and_raw_frames_are_encoded_once(reencode: str) -> None:
    out = OutputConfig(jpeg_quality=80, image_reencode=reencode)  # type: ignore[arg-type]
    big = _jpeg(10, 480, 640)
    row, _ = SampleMaker(CameraConfig(), out).make(_job(big))
    assert row is not None
    resized = decode_compressed(big, 320, 240)
    assert resized is not None
    assert row["image"] == encode_frame(resized, reencode, 80)
    assert frame_size(row["image"]) == (320, 240)
    pixels = _picture(11)
    raw = RawFrame("rgb8", 240, 320, 320 * 3, pixels.tobytes())
    row, _ = SampleMaker(CameraConfig(), out).make(_job(raw))
    assert row is not None and row["image"] == encode_frame(pixels, reencode, 80)
    if reencode == "png":  # lossless: the pixels come back as they were
        assert np.array_equal(decode_frame(row["image"]), pixels)
    else:
        assert row["image"][:2] == b"\xff\xd8"
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR),
                               [cv2.IMWRITE_JPEG_QUALITY, 80])
        assert ok and row["image"] == buf.tobytes()  # at the configured quality


def test_an_undecodable_source_frame_falls_back_and_is_counted() -> None:
    good, damaged = _jpeg(12), _jpeg(13)[:300]
    assert frame_size(damaged) == (320, 240) and not _full_decodes(damaged)
    maker = SampleMaker(CameraConfig(), OutputConfig())
    row, bad = maker.make(_job(damaged, good))
    assert row is not None and row["image"] == good and bad == [0]
    row, bad = maker.make(_job(damaged))
    assert row is None and bad == []  # remembered, not tried again


def _cv2_reference(data: bytes, flip: bool = False) -> np.ndarray:
    """What ``decode_frame`` gave before simplejpeg: cv2's BGR decode, to RGB, mirrored."""
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert bgr is not None
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    return rgb[:, ::-1] if flip else rgb


def _encodings() -> list[bytes]:
    """JPEGs as cameras and encoders write them: qualities, chroma subsampling, progressive,
    optimised Huffman tables, restart intervals, greyscale."""
    pic = cv2.cvtColor(_picture(20), cv2.COLOR_RGB2BGR)
    params: list[list[int]] = [[cv2.IMWRITE_JPEG_QUALITY, q] for q in (30, 75, 90, 95, 100)]
    params += [[cv2.IMWRITE_JPEG_SAMPLING_FACTOR, factor]  # 4:1:1, 4:2:2, 4:2:0, 4:4:4
               for factor in (0x411111, 0x211111, 0x221111, 0x111111)]
    params += [[cv2.IMWRITE_JPEG_PROGRESSIVE, 1], [cv2.IMWRITE_JPEG_OPTIMIZE, 1],
               [cv2.IMWRITE_JPEG_RST_INTERVAL, 4]]
    out = []
    for p in params:
        ok, buf = cv2.imencode(".jpg", pic, p)
        assert ok
        out.append(buf.tobytes())
    ok, grey = cv2.imencode(".jpg", cv2.cvtColor(pic, cv2.COLOR_BGR2GRAY))
    assert ok
    return [*out, grey.tobytes()]


def test_simplejpeg_gives_cv2s_pixels_bit_for_bit() -> None:
    """Plain JPEGs are decoded by simplejpeg (straight into the batch); every encoding
    gives exactly cv2's pixels, mirrored or not, into ``out`` or not."""
    import paad_data.store.frames as frames

    out = np.empty((240, 320, 3), np.uint8)
    for data in [*_encodings(), *(_jpeg(s) for s in range(30, 36))]:
        assert frames._simple_jpeg(np.frombuffer(data, np.uint8), None) is not None  # used
        for flip in (False, True):
            want = _cv2_reference(data, flip)
            assert np.array_equal(decode_frame(data, flip=flip), want)
            assert np.array_equal(decode_frame(memoryview(data), flip=flip), want)
            assert np.array_equal(decode_frame(data, flip=flip, forked=True), want)
            out[:] = 7
            assert decode_frame(data, out, flip=flip) is out and np.array_equal(out, want)


def test_without_simplejpeg_cv2_decodes_the_same(monkeypatch) -> None:
    import paad_data.store.frames as frames

    files = [*_encodings()[:3], _png(21)]
    with_it = [decode_frame(f, flip=k % 2 == 1) for k, f in enumerate(files)]
    monkeypatch.setattr(frames, "_SIMPLEJPEG", False)
    assert frames._simple_jpeg(np.frombuffer(files[0], np.uint8), None) is None
    for k, f in enumerate(files):
        assert np.array_equal(decode_frame(f, flip=k % 2 == 1), with_it[k])


def _with_exif_orientation(data: bytes, orientation: int) -> bytes:
    """The JPEG with an APP1 Exif segment (one IFD0 entry: Orientation) after SOI."""
    import struct

    tiff = b"MM\x00\x2a" + struct.pack(">I", 8) + struct.pack(">H", 1)
    tiff += struct.pack(">HHIHH", 0x0112, 3, 1, orientation, 0) + struct.pack(">I", 0)
    body = b"Exif\x00\x00" + tiff
    return data[:2] + b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body + data[2:]


@pytest.mark.parametrize("simplejpeg", [True, False])
def test_an_exif_orientation_is_ignored_frames_stay_in_the_sensors_geometry(
        monkeypatch: pytest.MonkeyPatch, simplejpeg: bool) -> None:
    """A 320 x 240 frame whose EXIF says "rotate": decoded as 320 x 240, the pixels of the
    same frame without EXIF, by simplejpeg and by cv2 alike (cv_bridge ignores it too)."""
    import paad_data.store.frames as frames
    from paad_data.sample.decode import decode_compressed

    if not simplejpeg:
        monkeypatch.setattr(frames, "_SIMPLEJPEG", False)
    plain = cv2.imencode(".jpg", _picture(22, 240, 320))[1].tobytes()
    turned = _with_exif_orientation(plain, 6)  # rotate 90 degrees clockwise to view
    assert cv2.imdecode(np.frombuffer(turned, np.uint8), cv2.IMREAD_COLOR).shape[:2] == (
        320, 240)  # what cv2 would do by default
    want = _cv2_reference(plain)
    assert np.array_equal(decode_frame(turned), want)
    out = np.empty((240, 320, 3), np.uint8)
    assert np.array_equal(decode_frame(turned, out, flip=True), want[:, ::-1])
    assert np.array_equal(decode_compressed(turned, 320, 240), want)  # extraction's decode


def test_damaged_jpegs_decode_or_fail_as_cv2_decides() -> None:
    """Truncated and corrupted JPEGs (which libjpeg often decodes with a warning, greying
    what is missing): decode_frame gives cv2's pixels where cv2 decodes, and refuses where
    cv2 refuses; a frame of another size is refused into ``out``."""
    rng = np.random.default_rng(3)
    out = np.empty((240, 320, 3), np.uint8)
    decoded = refused = 0
    for seed in range(4):
        data = _jpeg(40 + seed)
        cases = [data[:cut] for cut in rng.integers(100, len(data), 15)]
        for _ in range(30):
            damaged = bytearray(data)
            at = int(rng.integers(0, len(data)))
            damaged[at] = int(rng.integers(0, 256))
            cases.append(bytes(damaged))
        for case in cases:
            if _full_decodes(case):
                want = _cv2_reference(case)
                if want.shape != out.shape:
                    with pytest.raises(ValueError, match="expected"):
                        decode_frame(case, out)
                    continue
                assert np.array_equal(decode_frame(case, out), want)
                assert np.array_equal(decode_frame(case, flip=True), want[:, ::-1])
                decoded += 1
            else:
                with pytest.raises(ValueError, match="does not decode"):
                    decode_frame(case, out)
                refused += 1
    assert decoded > 20 and refused > 5
    with pytest.raises(ValueError, match="expected"):
        decode_frame(_jpeg(7, 240, 160), out)
    with pytest.raises(ValueError, match="expected"):
        decode_frame(_jpeg(7, 480, 640), out, flip=True)
