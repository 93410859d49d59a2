"""The sample process: per-sample work beside the reading process, with the same bytes as
the in-process path, and clear errors when it fails or dies."""

from __future__ import annotations

import logging
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from bags import BagSpec, write_bag

from paad_data.config import CameraConfig, ExtractConfig
from paad_data.errors import DatasetError
from paad_data.extraction import helper as helper_module
from paad_data.extraction import pipeline
from paad_data.extraction.helper import SampleProcess
from paad_data.extraction.pipeline import RecordingPass, array_specs
from paad_data.extraction.run import extract_recording
from paad_data.sample.builder import Job, portable_frame
from paad_data.sample.decode import decode_image
from paad_data.store import layout
from paad_data.store.frames import decode_frames

# Frame 30 and 59/60 fall back on an earlier frame; 85..94 leave the tick at 3 s with no
# fresh frame that decodes (a damaged_input drop).
BAD = {30, 59, 60, *range(85, 95)}


@pytest.fixture(scope="module")
def damaged_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("helper")
    return write_bag(root / "frames.bag", BagSpec(duration_s=8, bad_frames=BAD,
                                                  manual=[(5.0, 5.5)]))


def tree_bytes(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_helper_process_writes_the_same_bytes_as_the_threads(
        damaged_bag: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    trees, results, warned = [], [], []
    for helper in (False, True):
        ds = tmp_path / f"helper-{helper}"
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            result = extract_recording(damaged_bag, ds, ExtractConfig(), helper_process=helper)
        results.append(result)
        warned.append(sorted(r.getMessage() for r in caplog.records
                             if "does not decode" in r.getMessage()))
        trees.append(tree_bytes(layout.shard_path(ds, result.shard)))
    assert results[0].drops.get("damaged_input", 0) >= 1
    assert results[0].skips["undecodable_image"] >= 4
    assert results[0] == results[1]
    assert len(warned[0]) == results[0].skips["undecodable_image"]
    assert warned[0] == warned[1]
    assert any("/c/" in name for name in trees[0])
    assert trees[0].keys() == trees[1].keys()
    assert trees[0] == trees[1]


def test_a_failure_in_the_pass_stops_the_helper_and_leaves_no_shard(
        damaged_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pipeline, "PROGRESS_EVERY", 50)
    passes: list[RecordingPass] = []
    original = RecordingPass.__init__

    def keep(self: RecordingPass, *args: object, **kwargs: object) -> None:
        original(self, *args, **kwargs)  # type: ignore[arg-type]
        passes.append(self)

    def stop(status: pipeline.Progress) -> None:
        if status.messages >= 400:
            raise RuntimeError("stopped by the test")

    monkeypatch.setattr(RecordingPass, "__init__", keep)
    ds = tmp_path / "ds"
    with pytest.raises(RuntimeError, match="stopped by the test"):
        extract_recording(damaged_bag, ds, ExtractConfig(), progress=stop, helper_process=True)
    helper = passes[0].writer
    assert isinstance(helper, SampleProcess)
    assert helper._proc.poll() is not None  # killed, not left running
    assert list(layout.shards_dir(ds).iterdir()) == []


def _jobs(n: int) -> list[Job]:
    import cv2

    ok, jpeg = cv2.imencode(".jpg", np.full((240, 320, 3), 90, np.uint8))
    assert ok
    plan = np.stack([0.3 * np.arange(1, 10), np.zeros(9)], axis=1).astype(np.float32)
    return [Job(k, np.zeros(10, np.uint8), ((k, jpeg.tobytes()),), plan,
                np.ones(1081, np.float32)) for k in range(n)]


def _started(path: Path) -> SampleProcess:
    config = ExtractConfig()
    helper = SampleProcess(path)
    helper.start(array_specs(config), config.output.chunk_samples, config.output.compressor,
                 config.camera, config.output)
    return helper


def _submit_and_finish(helper: SampleProcess, jobs: list[Job]) -> None:
    for job in jobs:
        helper.submit(job)
    helper.finish()


def test_a_helper_that_dies_is_a_one_line_dataset_error(tmp_path: Path) -> None:
    helper = _started(tmp_path / "shard.zarr")
    for job in _jobs(40):
        helper.submit(job)
    helper._proc.kill()
    helper._proc.wait()
    with pytest.raises(DatasetError, match=r"shard\.zarr: writing failed: the sample process "
                                           r"ended with exit code -9") as err:
        _submit_and_finish(helper, _jobs(200))  # the broken pipe shows on a write or at the end
    assert "\n" not in str(err.value)
    helper.abort()


def test_a_helper_that_cannot_write_says_why(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    helper = _started(blocker / "shard.zarr")
    with pytest.raises(DatasetError, match=r"writing failed: (NotADirectoryError|"
                                           r"FileExistsError|FileNotFoundError)"):
        _submit_and_finish(helper, _jobs(100))
    helper.abort()


def test_a_finished_helper_gives_its_count_and_the_shard_reads_back(tmp_path: Path) -> None:
    import zarr

    helper = _started(tmp_path / "shard.zarr")
    for job in _jobs(45):
        helper.submit(job)
    summary = helper.finish()
    assert (summary.n_written, summary.bad_frames, summary.n_damaged) == (45, (), 0)
    assert helper.close({"note": "test"}) == 45
    group = zarr.open_group(str(tmp_path / "shard.zarr"), mode="r")
    assert group["stamp_ns"][:].tolist() == list(range(45))
    assert group.attrs["note"] == "test"
    assert (decode_frames(group["image"][:]) == 90).mean() > 0.99


def test_raw_frames_cross_to_the_helper_unchanged() -> None:
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 255, (240, 330, 3), dtype=np.uint8)  # step 330*3, width 320
    for encoding in ("rgb8", "bgr8"):
        msg = SimpleNamespace(encoding=encoding, height=240, width=320, step=330 * 3,
                              data=pixels.reshape(-1))
        frame = portable_frame(msg)
        cam = CameraConfig()
        np.testing.assert_array_equal(decode_image(frame, cam.width_px, cam.height_px),
                                      decode_image(msg, cam.width_px, cam.height_px))
    compressed = SimpleNamespace(data=np.frombuffer(b"\xff\xd8abc", np.uint8))
    assert portable_frame(compressed) == b"\xff\xd8abc"
    assert portable_frame(memoryview(b"xyz")) == b"xyz"


@pytest.mark.parametrize(("cores", "min_bytes", "expected"),
                         [(2, 0, True), (1, 0, False), (2, 1 << 40, False)])
def test_the_helper_is_used_with_two_cores_and_a_large_recording(
        damaged_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cores: int,
        min_bytes: int, expected: bool) -> None:
    from paad_data.extraction import shard as extract_module

    chosen: list[bool] = []
    original = RecordingPass.__init__

    def spy(self: RecordingPass, *args: object, **kwargs: object) -> None:
        original(self, *args, **kwargs)  # type: ignore[arg-type]
        chosen.append(self.helper_process)

    monkeypatch.setattr(RecordingPass, "__init__", spy)
    monkeypatch.setattr(extract_module, "usable_cores", lambda: cores)
    monkeypatch.setattr(extract_module, "HELPER_MIN_BYTES", min_bytes)
    extract_recording(damaged_bag, tmp_path / "ds", ExtractConfig())
    assert chosen == [expected]


def test_without_a_process_to_start_the_threads_do_the_work(
        damaged_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:

    def refuse(*args: object, **kwargs: object) -> None:
        raise OSError(24, "Too many open files")

    reference = extract_recording(damaged_bag, tmp_path / "threads", ExtractConfig(),
                                  helper_process=False)
    monkeypatch.setattr(helper_module.subprocess, "Popen", refuse)
    result = extract_recording(damaged_bag, tmp_path / "fallback", ExtractConfig(),
                               helper_process=True)
    assert result == reference
    assert tree_bytes(layout.shard_path(tmp_path / "fallback", result.shard)) == tree_bytes(
        layout.shard_path(tmp_path / "threads", reference.shard))


@pytest.mark.parametrize("helper", [False, True])
def test_a_recording_without_samples_leaves_no_writer_running(tmp_path: Path,
                                                               helper: bool) -> None:
    import threading

    from paad_data.errors import EmptyRecordingError

    bag = write_bag(tmp_path / "manual.bag", BagSpec(duration_s=6, manual=[(0.0, 6.0)]))
    with pytest.raises(EmptyRecordingError, match="no samples"):
        extract_recording(bag, tmp_path / "ds", ExtractConfig(), helper_process=helper)
    assert [t.name for t in threading.enumerate() if t.name == "shard-writer"] == []
    assert list(layout.shards_dir(tmp_path / "ds").iterdir()) == []


def test_a_helper_that_cannot_start_says_why(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    # The helper imports from this process's sys.path: without the project's, it fails.
    stdlib = [p for p in sys.path if p and "site-packages" not in p
              and not (Path(p) / "paad_data").exists()]
    monkeypatch.setattr(sys, "path", stdlib)
    helper = _started(tmp_path / "shard.zarr")
    monkeypatch.undo()
    with pytest.raises(DatasetError, match=r"exit code 1 before finishing \(.*No module "
                                           r"named") as err:
        _submit_and_finish(helper, _jobs(100))
    assert "\n" not in str(err.value)
    helper.abort()


def test_ctrl_c_is_left_to_the_reading_process(tmp_path: Path) -> None:
    import signal
    import time

    helper = _started(tmp_path / "shard.zarr")
    time.sleep(0.5)  # it ignores SIGINT from its first statement on
    helper._proc.send_signal(signal.SIGINT)  # as a Ctrl-C reaches the whole process group
    for job in _jobs(40):
        helper.submit(job)
    assert helper.finish().n_written == 40
    helper.abort()
