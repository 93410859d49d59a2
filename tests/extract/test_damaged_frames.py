"""Damaged but readable camera frames (libjpeg decodes them with a warning): a source
dataset keeps them as PNGs of cv2's pixels, so that no later reader makes libjpeg print."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import zarr

import paad_data
from paad_data.config import ExtractConfig
from paad_data.extraction.shard import extract_recording
from paad_data.store import layout
from paad_data.store.frames import decode_frame, jpeg_warning
from tests.extract.bags import BagSpec, cut_jpeg, frame_level, write_bag

CUT = set(range(40, 70))  # 1.3 s .. 2.3 s of a 30 Hz camera: the 3 Hz ticks in it pick them


def _jpeg(level: int, noise: bool = True) -> bytes:
    rng = np.random.default_rng(level)
    img = np.full((240, 320, 3), level, np.uint8)
    if noise:
        img = cv2.add(img, rng.integers(0, 40, img.shape, dtype=np.uint8))
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    return buf.tobytes()


def test_jpeg_warning_tells_clean_damaged_and_undetermined_frames() -> None:
    clean = _jpeg(100)
    assert jpeg_warning(clean) == ""
    assert "Corrupt JPEG data" in (jpeg_warning(cut_jpeg(clean)) or "")
    ok, png = cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))
    assert ok
    assert jpeg_warning(png.tobytes()) is None  # not a JPEG: cv2 decides
    assert jpeg_warning(b"\xff\xd8garbage!" * 10) is None  # does not decode at all


def test_jpeg_warning_finds_exactly_the_frames_libjpeg_prints_for(
        capfd: pytest.CaptureFixture[str]) -> None:
    """Mutated frames that cv2 decodes: libjpeg writes on fd 2 exactly for those that
    ``jpeg_warning`` finds a warning in."""
    rng = np.random.default_rng(5)
    base = _jpeg(90)
    scan = base.index(b"\xff\xda") + 20
    kinds = {"printed": 0, "silent": 0}
    for _ in range(300):
        data = bytearray(base)
        if rng.random() < 0.5:  # a few bytes of the entropy-coded data changed
            for _ in range(int(rng.integers(1, 4))):
                data[int(rng.integers(scan, len(data) - 2))] = int(rng.integers(0, 256))
        else:  # cut inside the data, closed with EOI
            data = data[: int(rng.integers(scan, len(data) - 2))] + b"\xff\xd9"
        capfd.readouterr()
        decoded = cv2.imdecode(np.frombuffer(bytes(data), np.uint8), cv2.IMREAD_COLOR)
        printed = bool(capfd.readouterr().err)
        if decoded is None:
            continue
        warning = jpeg_warning(bytes(data))
        assert warning is not None
        assert printed == bool(warning), (printed, warning)
        kinds["printed" if printed else "silent"] += 1
    assert kinds["printed"] > 20 and kinds["silent"] > 20, kinds


@pytest.fixture(scope="module")
def cut_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_bag(tmp_path_factory.mktemp("cut") / "cut.bag",
                     BagSpec(duration_s=5, cut_frames=CUT))


@pytest.mark.parametrize("helper", [False, True])
def test_a_damaged_frame_is_kept_as_png_of_cv2s_pixels_and_reported(
        cut_bag: Path, tmp_path: Path, helper: bool, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING):
        result = extract_recording(cut_bag, tmp_path / "ds", ExtractConfig(),
                                   helper_process=helper)
    warned = [r.getMessage() for r in caplog.records if "is damaged (libjpeg" in r.getMessage()]
    n = result.skips.get("damaged_image", 0)
    assert n >= 2 and len(warned) == n
    assert "undecodable_image" not in result.skips  # kept, not skipped
    group = zarr.open_group(str(layout.shard_path(tmp_path / "ds", result.shard)), mode="r")
    stored = list(group["image"][:])
    pngs = [i for i, b in enumerate(stored) if bytes(b[:4]) == b"\x89PNG"]
    assert len(pngs) >= n  # a frame picked by consecutive ticks is stored for each
    levels = {int(decode_frame(stored[i])[0, 0, 0]) for i in pngs}
    assert levels <= {frame_level(i) for i in CUT}
    # The first damaged frame stored decodes to the pixels cv2 gives for its source.
    first = decode_frame(stored[pngs[0]])
    level = int(first[0, 0, 0])
    source = cut_jpeg(_bag_frame(level))
    expected = cv2.cvtColor(cv2.imdecode(np.frombuffer(source, np.uint8), cv2.IMREAD_COLOR),
                            cv2.COLOR_BGR2RGB)
    assert np.array_equal(first, expected)
    assert (first[-1] != first[0]).any()  # libjpeg's grey below the cut
    # Every other frame is its source JPEG, as before.
    assert all(bytes(b[:2]) == b"\xff\xd8" for i, b in enumerate(stored) if i not in pngs)


def _bag_frame(level: int) -> bytes:
    """The JPEG ``write_bag`` writes for a frame of ``level``."""
    img = np.full((240, 320, 3), level, dtype=np.uint8)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    return buf.tobytes()


def test_reading_a_dataset_with_damaged_frames_prints_nothing(
        cut_bag: Path, tmp_path: Path) -> None:
    """Through the public API, in a fresh process: not one line on stderr."""
    (result,) = paad_data.extract([cut_bag], tmp_path / "ds", workers=2)
    assert result.skips.get("damaged_image", 0) >= 2
    code = ("import sys, paad_data; ds = paad_data.open_dataset(sys.argv[1]); "
            "print(sum(int(ds[i]['image'].mean() > 0) for i in range(len(ds))))")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "ds")],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) == result.n_samples
    assert done.stderr == ""


def test_many_bad_frames_are_warned_about_ten_then_counted(tmp_path: Path,
                                                             caplog: pytest.LogCaptureFixture
                                                             ) -> None:
    from paad_data.extraction.pipeline import FRAME_WARNINGS

    bad = set(range(20, 400, 2))  # every other frame of 0.7 s .. 13.3 s: the ticks pick many
    bag = write_bag(tmp_path / "bad.bag", BagSpec(duration_s=15, bad_frames=bad,
                                                  cut_frames={i + 1 for i in bad}))
    with caplog.at_level(logging.WARNING):
        result = extract_recording(bag, tmp_path / "ds", ExtractConfig(), helper_process=False)
    lines = [r.getMessage() for r in caplog.records]
    for kind, one in (("undecodable_image", "does not decode; skipped"),
                      ("damaged_image", "is damaged (libjpeg")):
        n = result.skips[kind]
        assert n > FRAME_WARNINGS
        assert sum(one in line for line in lines) == FRAME_WARNINGS
        (rest,) = [line for line in lines if f"{n} in all" in line and kind in line]
        assert f"{n - FRAME_WARNINGS} more camera frames" in rest
