"""How extraction checks that a frame decodes: the full decode against cheaper checks.

    python benchmarks/frame_bench.py [--recording BAG] [--frames 300] [--damaged 40]

Takes every 10th camera frame of the recording (default: the 10-minute synthetic bag of
extract_bench.py, /tmp/bench/synth-10min-bag), times per frame (one thread, CPU time,
median of 3): ``cv2.imdecode`` (IMREAD_COLOR), the same plus BGR to RGB, and
``IMREAD_REDUCED_COLOR_8`` / ``IMREAD_REDUCED_GRAYSCALE_8`` (1/8 scale). Then damages
``--damaged`` frames many ways (truncated at many points, single bytes changed, 64-byte
runs overwritten) and counts where the reduced decode and the full decode disagree about
whether the frame decodes; and, for ``paad_data.store.frames.jpeg_warning`` (simplejpeg,
``strict``, at 1/8 scale, the check source extraction makes first, also timed), where a
frame it calls clean is refused by the full decode, and where libjpeg prints a warning on
stderr during the full decode of a frame that decodes but ``jpeg_warning`` found no warning
in it, or the other way round.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from paad_data.config import ExtractConfig
from paad_data.recording import open_recording
from paad_data.store.frames import jpeg_warning


def frames_of(recording: Path, n: int) -> list[bytes]:
    topic = ExtractConfig().topics.camera.topic
    out: list[bytes] = []
    with open_recording(recording) as rec:
        for i, message in enumerate(rec.messages([topic])):
            if i % 10 == 0:
                out.append(bytes(message.msg.data))
            if len(out) >= n:
                break
    return out


def decodes(data: bytes, flag: int) -> bool:
    buf = np.frombuffer(data, np.uint8)
    return bool(buf.size) and cv2.imdecode(buf, flag) is not None


def damaged(frames: list[bytes], rng: np.random.Generator) -> list[bytes]:
    cases = []
    for data in frames:
        n = len(data)
        cases += [data[:cut] for cut in (*range(0, 700, 7), *rng.integers(700, n, 40))]
        for _ in range(60):
            copy = bytearray(data)
            copy[int(rng.integers(0, n))] = int(rng.integers(0, 256))
            cases.append(bytes(copy))
        for _ in range(20):
            copy = bytearray(data)
            at = int(rng.integers(0, n - 64))
            copy[at : at + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
            cases.append(bytes(copy))
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", type=Path,
                        default=Path("/tmp/bench/synth-10min-bag/2021-06-01-09-00-00.bag"))
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--damaged", type=int, default=40)
    args = parser.parse_args()
    recording = args.recording
    if recording.is_dir() or not recording.exists():
        recording = sorted(recording.parent.glob("*.bag"))[0]
    cv2.setNumThreads(1)
    frames = frames_of(recording, args.frames)
    print(f"{len(frames)} frames of {recording}, {np.mean([len(f) for f in frames]):,.0f} "
          "bytes on average")
    ways = {
        "full decode (IMREAD_COLOR)": lambda b: cv2.imdecode(np.frombuffer(b, np.uint8),
                                                             cv2.IMREAD_COLOR),
        "full decode + BGR to RGB": lambda b: cv2.cvtColor(
            cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB),
        "IMREAD_REDUCED_COLOR_8": lambda b: cv2.imdecode(np.frombuffer(b, np.uint8),
                                                         cv2.IMREAD_REDUCED_COLOR_8),
        "IMREAD_REDUCED_GRAYSCALE_8": lambda b: cv2.imdecode(np.frombuffer(b, np.uint8),
                                                             cv2.IMREAD_REDUCED_GRAYSCALE_8),
        "jpeg_warning (simplejpeg 1/8)": jpeg_warning,
    }
    for name, way in ways.items():
        times = []
        for _ in range(3):
            started = time.process_time()
            for data in frames:
                way(data)
            times.append((time.process_time() - started) / len(frames))
        print(f"{name:28s} {sorted(times)[1] * 1e3:.3f} CPU-ms per frame (median of 3)")
    cases = damaged(frames[: args.damaged], np.random.default_rng(0))
    refused = disagree = 0
    for data in cases:
        full = decodes(data, cv2.IMREAD_COLOR)
        refused += not full
        disagree += full != decodes(data, cv2.IMREAD_REDUCED_COLOR_8)
    print(f"{len(cases)} damaged frames: the full decode refuses {refused}; the 1/8-scale "
          f"decode disagrees with it on {disagree}")
    warned = undetermined = clean_refused = missed = false_alarm = 0
    for data in cases:
        decoded, printed = _decode_watching_stderr(data)
        warning = jpeg_warning(data)
        undetermined += warning is None
        clean_refused += warning == "" and decoded is None
        if decoded is not None and warning is not None:
            warned += bool(warning)
            missed += printed and not warning
            false_alarm += bool(warning) and not printed
    print(f"jpeg_warning: {warned} decodable frames with a warning, {undetermined} left to "
          f"cv2; clean but refused by the full decode {clean_refused}; libjpeg printed where "
          f"no warning was found {missed}; a warning found where libjpeg printed nothing "
          f"{false_alarm}")


def _decode_watching_stderr(data: bytes) -> tuple[object, bool]:
    """cv2's full decode of ``data``, and whether libjpeg wrote anything on fd 2 meanwhile."""
    with tempfile.TemporaryFile() as sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            decoded = (cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
                       if data else None)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        return decoded, sink.tell() > 0


if __name__ == "__main__":
    main()
