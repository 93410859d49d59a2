"""Each injected fault is found by extraction at the truth's time, within one message
period, with the truth's duration; a clean recording gives no findings."""

from __future__ import annotations

from typing import Any

import pytest
from health_support import Extracted, health

from paad_data.synth import RATES_HZ

_NS = 1_000_000_000


def _one(x: Extracted, kind: str) -> dict[str, Any]:
    found = [f for f in health(x)["findings"] if f["kind"] == kind]
    assert len(found) == 1, (kind, health(x)["findings"])
    return found[0]


def _fault(x: Extracted, kind: str) -> dict[str, Any]:
    (fault,) = [f for f in x.truth["faults"] if f["kind"] == kind]
    return fault


@pytest.mark.parametrize(("fault", "finding", "role"), [
    ("camera_freeze", "camera_frozen", "camera"),
    ("lidar_blind", "lidar_blinded", "lidar"),
    ("plan_stale", "plan_stale", "plan"),
    ("mode_flap", "mode_flapping", "mode"),
])
def test_fault_found_at_its_time_with_its_duration(faulty: Extracted, fault: str, finding: str,
                                                   role: str) -> None:
    truth = _fault(faulty, fault)
    got = _one(faulty, finding)
    period = _NS / RATES_HZ[role]
    start, end = truth["start"]["ns"], truth["end"]["ns"]
    assert got["stream"] == role
    assert abs(got["start_ns"] - start) <= period, (got, truth)
    assert abs(got["end_ns"] - end) <= period, (got, truth)
    if finding == "mode_flapping":  # a count of changes: one per message but the last
        assert abs(got["value"] - truth["messages"]["mode"]["count"]) <= 1
        assert abs(got["duration_s"] - (end - start) / _NS) <= period / _NS + 1e-3
    else:
        assert abs(got["duration_s"] - (end - start) / _NS) <= period / _NS + 1e-3
        assert got["value"] == got["duration_s"]


def test_faulty_recording_has_no_other_findings(faulty: Extracted) -> None:
    kinds = sorted(f["kind"] for f in health(faulty)["findings"])
    assert kinds == ["camera_frozen", "lidar_blinded", "mode_flapping", "plan_stale"]


def test_severity_follows_the_fail_thresholds(faulty: Extracted) -> None:
    # frozen 5.5 s >= 5 s fail; blinded 3.25 s < 5 s; stale plan 4 s >= 3 s; 20 changes >= 6
    severity = {f["kind"]: f["severity"] for f in health(faulty)["findings"]}
    assert severity == {"camera_frozen": "fail", "lidar_blinded": "warn",
                        "plan_stale": "fail", "mode_flapping": "fail"}


def test_clock_jump_found_on_every_stream_at_its_time(jumped: Extracted) -> None:
    truth = _fault(jumped, "clock_jump")
    jumps = [f for f in health(jumped)["findings"] if f["kind"] == "stamp_jump"]
    assert sorted(f["stream"] for f in jumps) == ["camera", "lidar", "mode", "plan"]
    for f in jumps:
        first = truth["messages"][f["stream"]]["first"]["ns"]
        assert abs(f["start_ns"] - first) <= _NS / RATES_HZ[f["stream"]], f
        assert f["value"] == pytest.approx(5.0, abs=0.08)
    assert {f["kind"] for f in health(jumped)["findings"]} == {"stamp_jump"}
    assert all(s["jumps"] == 1 for s in health(jumped)["streams"].values())


def test_clean_recording_has_no_findings(clean: Extracted) -> None:
    h = health(clean)
    assert h["findings"] == [] and h["omitted"] == {}
    assert "faults" not in clean.truth
    cam = h["streams"]["camera"]
    assert cam["rate_hz"] == pytest.approx(30.0, rel=1e-3)
    assert cam["gaps"] == 0 and cam["backwards"] == 0 and cam["duplicates"] == 0
    assert 0.03 <= cam["latency_s"]["p50"] <= 0.06  # the simulator's 30-60 ms
    ticks = h["ticks"]["roles"]
    assert all(r["stale_fraction"] == 0 for r in ticks.values())
    assert ticks["lidar"]["age_max_s"] <= ticks["lidar"]["max_age_s"]
