"""SIGKILL an extraction at many moments: the dataset is as before or gains only complete
shards; a rerun completes it with the same bytes as an uninterrupted run. A rerun on a
complete dataset touches no shard unless --force."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from paad_data import names
from paad_data.extraction.run import extract
from paad_data.store import layout
from paad_data.store.index import build_index, complete_shards
from paad_data.store.validate import array_checksums, validate_dataset
from tests.faults.conftest import Reference, extract_command

Trigger = Callable[[Path, float], bool]  # (dataset, seconds since start) -> kill now


def after(seconds: float) -> Trigger:
    return lambda ds, t: t >= seconds


def _tmp_shards(ds: Path) -> list[str]:
    folder = layout.shards_dir(ds)
    if not folder.is_dir():
        return []
    return [p.name for p in folder.iterdir() if p.name.startswith(names.TMP_PREFIX)]


def writing(recording: str, extra_s: float = 0.0) -> Trigger:
    """While ``recording``'s temporary shard exists, ``extra_s`` after it appeared."""
    seen: list[float] = []

    def trigger(ds: Path, t: float) -> bool:
        if not seen and any(recording in name for name in _tmp_shards(ds)):
            seen.append(t)
        return bool(seen) and t >= seen[0] + extra_s

    return trigger


def shards_done(n: int) -> Trigger:
    return lambda ds, t: len(complete_shards(ds)) >= n


def run_and_kill(command: list[str], ds: Path, trigger: Trigger, timeout_s: float = 120
                 ) -> tuple[bool, float]:
    """Start ``command``; SIGKILL it when ``trigger`` fires. (killed, seconds it ran)."""
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None:
            now = time.perf_counter() - start
            if trigger(ds, now):
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait()
                return True, now
            assert now < timeout_s, "extraction did not finish"
            time.sleep(0.002)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return False, time.perf_counter() - start


def index_table(ds: Path) -> Any:
    return pq.read_table(layout.index_path(ds))


def check_after_kill(ds: Path, ref_sums: dict[str, Any], before: set[str]) -> set[str]:
    """As before, or more complete shards; never a partial one counted. Returns the shards."""
    shards = set(complete_shards(ds))
    assert before <= shards
    report = validate_dataset(ds) if ds.is_dir() else None
    if report is not None and not report.ok:
        # Only a first run that never got to its index may lack it.
        assert not before, report.problems
        assert not layout.index_path(ds).is_file(), report.problems
        assert all(p.split(":")[0].endswith((names.INDEX_FILE, names.DATASET_META_FILE))
                   for p in report.problems), report.problems
    if shards:
        sums = array_checksums(ds)
        assert set(sums) == shards  # leftovers are not counted
        for shard in shards:  # each complete shard is the finished one, byte for byte
            assert sums[shard] == ref_sums[shard]
        assert set(build_index(ds)[names.COL_SHARD].to_pylist()) == shards
    return shards


def test_sigkill_at_many_moments_then_rerun(reference: Reference, tmp_path: Path) -> None:
    recs = reference.recordings
    ref_sums = array_checksums(reference.dataset)
    ref_index = index_table(reference.dataset)
    assert len(ref_sums) == 3
    rng = random.Random(10)
    span = reference.duration_s
    delay = rng.uniform(0.3, 0.9) * span
    moments: list[tuple[str, Trigger]] = [
        ("0.4 s (starting up)", after(0.4)),
        ("rec1 shard being written", writing("rec1", 0.05)),
        ("first shard installed", shards_done(1)),
        ("rec2 shard being written, +0.15 s", writing("rec2", 0.15)),
        ("third shard installed (index next)", shards_done(3)),
        # Random moments inside a shard's write, and anywhere in a run that lasts ``span``.
        *((f"rec{k} shard being written, +{d:.3f} s", writing(f"rec{k}", d))
          for k, d in ((1, rng.uniform(0.0, 0.2)), (3, rng.uniform(0.0, 0.2)))),
        (f"random {delay:.2f} s", after(delay)),
    ]
    killed = []
    for k, (label, trigger) in enumerate(moments):
        ds = tmp_path / f"ds{k}"
        was_killed, at_s = run_and_kill(extract_command(recs, ds), ds, trigger)
        if not was_killed:
            continue
        shards = check_after_kill(ds, ref_sums, set())
        killed.append((label, round(at_s, 2), len(shards), len(_tmp_shards(ds))))
        extract(recs, ds, workers=1)  # the rerun
        assert array_checksums(ds) == ref_sums
        assert index_table(ds).equals(ref_index)
        assert validate_dataset(ds).ok
    print("killed at:", killed)  # shown with pytest -s
    assert len({label for label, *_ in killed}) >= 5, killed
    assert any(n == 0 for _, _, n, _ in killed) and any(n > 0 for _, _, n, _ in killed)


def test_kill_while_adding_to_or_replacing_a_complete_dataset(reference: Reference,
                                                              tmp_path: Path) -> None:
    recs = reference.recordings
    ref_sums = array_checksums(reference.dataset)
    # A dataset holding rec1, then a run adding rec2 and rec3, killed mid-way.
    ds = tmp_path / "adding"
    extract(recs[:1], ds, workers=1)
    before = set(complete_shards(ds))
    was_killed, _ = run_and_kill(extract_command(recs, ds), ds, writing("rec2", 0.1))
    assert was_killed
    check_after_kill(ds, ref_sums, before)
    assert validate_dataset(ds).ok  # the old index still matches its shards
    # A complete dataset re-extracted with --force, killed while replacing rec2's shard.
    full = tmp_path / "force"
    shutil.copytree(reference.dataset, full)
    was_killed, _ = run_and_kill(extract_command(recs, full, "--force"), full,
                                 writing("rec2", 0.1))
    assert was_killed
    assert check_after_kill(full, ref_sums, set(ref_sums)) == set(ref_sums)
    assert validate_dataset(full).ok
    extract(recs, full, workers=1)
    assert array_checksums(full) == ref_sums


def _mtimes(ds: Path) -> dict[str, int]:
    return {str(p.relative_to(ds)): p.stat().st_mtime_ns
            for p in layout.shards_dir(ds).rglob("*")}


def test_rerun_on_a_complete_dataset_does_nothing_unless_forced(reference: Reference,
                                                                tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    shutil.copytree(reference.dataset, ds)
    # copytree keeps the recordings' paths and the shards' attributes; mtimes are now ours.
    before = _mtimes(ds)
    proc = subprocess.run(extract_command(reference.recordings, ds), capture_output=True,
                          text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count(": unchanged:") == 3, proc.stdout
    assert _mtimes(ds) == before
    assert index_table(ds).equals(index_table(reference.dataset))
    results = extract(reference.recordings, ds, workers=1, force=True)
    assert not any(r.up_to_date for r in results)
    after_force = _mtimes(ds)
    assert set(after_force) == set(before)
    assert all(after_force[k] != before[k] for k in before if k.endswith("zarr.json"))
    assert array_checksums(ds) == array_checksums(reference.dataset)


@pytest.mark.parametrize("name", ["index", "meta"])
def test_leftover_temporary_index_is_not_data(reference: Reference, tmp_path: Path,
                                              name: str) -> None:
    """A kill while the index is being replaced leaves a .tmp- file beside the old one."""
    ds = tmp_path / "ds"
    shutil.copytree(reference.dataset, ds)
    target = names.INDEX_FILE if name == "index" else names.DATASET_META_FILE
    (ds / f"{names.TMP_PREFIX}{target}").write_bytes(b"PAR1 half written")
    assert validate_dataset(ds).ok
    extract(reference.recordings, ds, workers=1)
    assert index_table(ds).equals(index_table(reference.dataset))
