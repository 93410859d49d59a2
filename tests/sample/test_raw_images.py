"""Raw sensor_msgs/Image frames: every supported encoding to the same RGB frame; an
unsupported one is one error naming it."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from paad_data.sample.decode import RAW_ENCODINGS, decode_image

H, W = 24, 32


def _rgb() -> np.ndarray:
    """Smooth colours (so that demosaicing and 4:2:2 chroma stay close)."""
    y, x = np.mgrid[0:H, 0:W]
    return np.stack([40 + 5 * x, 200 - 4 * y, 90 + 2 * x + y], axis=2).astype(np.uint8)


def _message(encoding: str, rgb: np.ndarray, pad: int = 0, big: bool = False
             ) -> SimpleNamespace:
    """``rgb`` as a raw Image of ``encoding`` (rows padded by ``pad`` bytes)."""
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    if encoding in ("rgb8", "rgba8"):
        px = rgb if encoding == "rgb8" else np.dstack([rgb, np.full((H, W), 7, np.uint8)])
    elif encoding in ("bgr8", "bgra8"):
        px = rgb[:, :, ::-1] if encoding == "bgr8" else np.dstack(
            [rgb[:, :, ::-1], np.full((H, W), 7, np.uint8)])
    elif encoding in ("mono8", "8UC1"):
        px = grey
    elif encoding in ("mono16", "16UC1"):
        px = (grey.astype(np.uint16) * 256 + 77).astype(">u2" if big else "<u2")
        px = px.view(np.uint8).reshape(H, W, 2)
    elif encoding.startswith("bayer_"):
        pattern = encoding[6:10].upper()
        px = np.zeros((H, W), np.uint8)
        for i, letter in enumerate(pattern):
            dy, dx = divmod(i, 2)
            px[dy::2, dx::2] = rgb[dy::2, dx::2, "RGB".index(letter)]
    else:  # 4:2:2 (BT.601, video range): Y for every pixel, U and V for each pair
        r, g, b = (rgb[:, :, i].astype(np.float64) for i in range(3))
        y = np.rint(16 + 0.257 * r + 0.504 * g + 0.098 * b).astype(np.uint8)
        cb = 128 - 0.148 * r - 0.291 * g + 0.439 * b
        cr = 128 + 0.439 * r - 0.368 * g - 0.071 * b
        u = np.rint((cb[:, 0::2] + cb[:, 1::2]) / 2).astype(np.uint8)
        v = np.rint((cr[:, 0::2] + cr[:, 1::2]) / 2).astype(np.uint8)
        px = np.zeros((H, W, 2), np.uint8)
        uyvy = encoding in ("yuv422", "uyvy")
        px[:, 0::2, 0 if uyvy else 1] = u
        px[:, 1::2, 0 if uyvy else 1] = v
        px[:, :, 1 if uyvy else 0] = y
    rows = px.reshape(H, -1)
    rows = np.hstack([rows, np.full((H, pad), 255, np.uint8)])
    return SimpleNamespace(encoding=encoding, height=H, width=W, step=rows.shape[1],
                           is_bigendian=int(big), data=rows.reshape(-1).copy())


@pytest.mark.parametrize("encoding", list(RAW_ENCODINGS))
def test_every_supported_encoding_gives_the_frame(encoding: str) -> None:
    rgb = _rgb()
    got = decode_image(_message(encoding, rgb, pad=4), W, H)
    assert got is not None and got.shape == (H, W, 3) and got.dtype == np.uint8
    if encoding in ("rgb8", "bgr8", "rgba8", "bgra8"):
        assert np.array_equal(got, rgb)
        return
    if encoding in ("mono8", "8UC1", "mono16", "16UC1"):
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        assert np.array_equal(got, np.dstack([grey] * 3))  # 16 bits: v / 256, rounded
        return
    inner = (slice(2, -2), slice(2, -2))  # demosaicing and chroma at the edges differ
    assert np.abs(got[inner].astype(int) - rgb[inner]).max() <= 12


def test_big_endian_16_bit_grey_is_read_as_such() -> None:
    rgb = _rgb()
    little = decode_image(_message("mono16", rgb), W, H)
    big = decode_image(_message("mono16", rgb, big=True), W, H)
    assert little is not None and big is not None and np.array_equal(little, big)


def test_an_unsupported_encoding_is_one_error_naming_it(tmp_path) -> None:
    from paad_data.errors import TopicError
    from paad_data.sample.decode import RawReader

    class Rec:
        info = SimpleNamespace(path=tmp_path / "x.bag")

        def decode(self, raw):
            return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(
                sec=1, nanosec=0)), encoding="32FC1", height=2, width=2, step=8,
                data=bytes(16))

    from paad_data.recording.base import RawMessage

    raw = RawMessage("/cam", 1, b"", "sensor_msgs/msg/Image")
    with pytest.raises(TopicError, match=r"x\.bag: topic /cam \(camera\): raw Image "
                                         r"encoding '32FC1' is not supported") as err:
        RawReader(Rec(), 9).read("camera", raw)
    assert "\n" not in str(err.value)


def test_16_bit_grey_keeps_its_byte_order_on_the_way_to_the_helper_process() -> None:
    from paad_data.sample.builder import portable_frame

    msg = _message("mono16", _rgb(), big=True)
    want = decode_image(msg, W, H)
    assert want is not None
    assert np.array_equal(decode_image(portable_frame(msg), W, H), want)


def test_a_4_2_2_frame_of_odd_width_is_undecodable_not_an_error() -> None:
    msg = SimpleNamespace(encoding="yuv422", height=4, width=5, step=10, is_bigendian=0,
                          data=bytes(40))
    assert decode_image(msg, W, H) is None
