"""The recording-health monitor's own cost, apart from the rest of extraction.

    python benchmarks/health_bench.py [--recording BAG] [--runs 7] [--work DIR]

One extraction pass (no writer) records every message the sample stage hands the
monitor; then a fresh monitor is fed those messages and writes its report, ``--runs``
times, timed in CPU seconds (this process only). Without --recording, the 10-minute
synthetic bag of ``extract_bench.py`` (written into --work if it is not there yet).
Compare the median with the CPU time of ``extract_bench.py``'s c (docs/performance.md).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

from extract_bench import synth_recording

from paad_data.config import ExtractConfig
from paad_data.extraction.pipeline import RecordingPass
from paad_data.health import Monitor
from paad_data.sample import builder


def recorded_messages(bag: Path) -> tuple[list[tuple[str, int, int, int | None, Any]],
                                           dict[str, str]]:
    """Every (role, stamp, receive, time, view) the monitor is handed in one pass."""
    calls: list[tuple[str, int, int, int | None, Any]] = []
    read = builder.MessageReader.read

    def spying(self: builder.MessageReader, raw: Any) -> Any:
        if self.observe is not None and not hasattr(self, "_spied"):
            self._spied = True  # type: ignore[attr-defined]
            for role, hook in list(self.observe.items()):
                def wrapped(s: int, r: int, t: int | None, v: Any, hook: Any = hook,
                            role: str = role) -> None:
                    calls.append((role, s, r, t, v))
                    hook(s, r, t, v)
                self.observe[role] = wrapped
        return read(self, raw)

    builder.MessageReader.read = spying  # type: ignore[method-assign]
    try:
        out = RecordingPass(bag, ExtractConfig()).run(None)
    finally:
        builder.MessageReader.read = read  # type: ignore[method-assign]
    return calls, {role: rt.topic for role, rt in out.topics.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", type=Path)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench"))
    args = parser.parse_args()
    bag = args.recording or synth_recording(args.work)
    calls, topics = recorded_messages(bag)
    seconds = []
    for _ in range(args.runs):
        monitor = Monitor(ExtractConfig().health, topics)
        hooks = monitor.observers()
        started = time.process_time()
        for role, stamp, receive, at, view in calls:
            hooks[role](stamp, receive, at, view)
        monitor.report(mode_times=[0], mode_auto=[True], ages={r: [] for r in topics},
                       max_age_ns=dict.fromkeys(topics, 1), drops={}, n_ticks=1,
                       drop_runs=[], end_ns=0)
        seconds.append(time.process_time() - started)
    runs = ", ".join(f"{s:.3f}" for s in seconds)
    print(f"{bag}: {len(calls)} messages; health monitor CPU median "
          f"{statistics.median(seconds):.3f} s (runs {runs}); "
          f"{1e6 * statistics.median(seconds) / max(len(calls), 1):.1f} us per message")


if __name__ == "__main__":
    main()
