"""Train/serve parity: replaying a recording at the extraction's ticks gives the model
exactly the arrays of the shard's samples, byte for byte, for every synthetic format and
both selection rules (the sample stage builds both)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.extraction.run import extract
from paad_data.replay.stream import SCORED, StreamSettings, stream_recording
from paad_data.store.frames import frame_of
from paad_data.store.layout import open_shard
from paad_data.synth import FORMATS, Knobs, write_recording

ARRAYS = (names.ARR_IMAGE, names.ARR_PATH_IMAGE, names.ARR_PATH_XY, names.ARR_LIDAR)
FILE_NAMES = {"bag": "r.bag", "ros2": "r2", "ros2-mcap": "r2m", "mcap": "r.mcap",
              "mcap-cdr": "rc.mcap"}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("parity")
    knobs = Knobs(failure_every_s=6.0, weediness=0.9, draft_camera=True)
    return {fmt: write_recording(root / fmt / FILE_NAMES[fmt], fmt=fmt, seed=3, minutes=0.3,
                                 day_index=0, knobs=knobs)
            for fmt in FORMATS}


class Recorder:
    """A predictor that keeps every array it is given, by step time."""

    def __init__(self) -> None:
        self.seen: dict[int, dict[str, np.ndarray]] = {}

    def __call__(self, batch: dict[str, np.ndarray]) -> np.ndarray:
        for k, stamp in enumerate(batch[names.ARR_STAMP].tolist()):
            self.seen[stamp] = {name: batch[name][k].copy() for name in ARRAYS}
        return np.zeros((len(batch[names.ARR_STAMP]), names.HORIZON), np.float32)


@pytest.mark.parametrize("select", ["stamp", "receive"])
@pytest.mark.parametrize("fmt", FORMATS)
def test_replay_at_the_extraction_ticks_gives_the_shard_arrays(
        recordings: dict[str, Path], tmp_path: Path, fmt: str, select: str) -> None:
    base = ExtractConfig()
    config = dataclasses.replace(base, sampling=dataclasses.replace(base.sampling, select=select))
    (result,) = extract([recordings[fmt]], tmp_path / "ds", config)
    group = open_shard(tmp_path / "ds", result.shard)
    stamps = np.asarray(group[names.ARR_STAMP][:])
    assert len(stamps) > 20
    # The grid's other ticks (every 1/3 s from the first kept one, up to the last) too: a
    # tick extraction dropped must not be scored.
    period = 1e9 / config.sampling.rate_hz
    span = round((stamps[-1] - stamps[0]) / period)
    grid = sorted(set(stamps.tolist())
                  | {int(stamps[0] + round(k * period)) for k in range(span)})
    recorder = Recorder()
    trace = stream_recording(recordings[fmt], config, recorder,
                             StreamSettings(rate_hz=config.sampling.rate_hz, ticks=tuple(grid)))
    scored = set(trace.tick_ns[trace.status == SCORED].tolist())
    assert scored == set(stamps.tolist())
    for i, stamp in enumerate(stamps.tolist()):
        got = recorder.seen[stamp]
        for name in ARRAYS:
            # A source shard's stored JPEG decodes to the frame replay decoded (one decoder).
            want = (frame_of(group[name][i]) if name == names.ARR_IMAGE
                    else np.asarray(group[name][i]))
            assert got[name].dtype == want.dtype, (name, i)
            assert got[name].tobytes() == want.tobytes(), (fmt, select, name, i)


def test_the_two_rules_pick_differently(recordings: dict[str, Path], tmp_path: Path) -> None:
    """The synthetic messages arrive tens of ms after their stamps, so at the same ticks the
    two rules must choose other frames (else the parity test could not tell them apart)."""
    config = ExtractConfig()
    (result,) = extract([recordings["bag"]], tmp_path / "ds", config)
    ticks = tuple(np.asarray(open_shard(tmp_path / "ds", result.shard)[names.ARR_STAMP][:]))
    seen = {}
    for select in ("stamp", "receive"):
        recorder = Recorder()
        stream_recording(recordings["bag"], config, recorder,
                         StreamSettings(rate_hz=3.0, ticks=ticks, select=select))
        seen[select] = recorder.seen
    common = set(seen["stamp"]) & set(seen["receive"])
    assert len(common) > 20
    differ = [t for t in common if not np.array_equal(seen["stamp"][t][names.ARR_IMAGE],
                                                      seen["receive"][t][names.ARR_IMAGE])]
    assert len(differ) > len(common) // 2
