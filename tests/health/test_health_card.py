"""The dataset card's health table and pictures: the spans drawn sit at the truth's times."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from health_support import Extracted, health

from paad_data import names
from paad_data.synth import RATES_HZ
from paad_data.viz.card import write_card
from paad_data.viz.health import health_figure, health_lanes

_NS = 1_000_000_000
SPANS = [("camera_freeze", "camera", "camera_frozen"), ("lidar_blind", "lidar", "lidar_blinded"),
         ("plan_stale", "plan", "plan_stale"), ("mode_flap", "mode", "mode_flapping")]


def _truth(x: Extracted, kind: str) -> tuple[int, int]:
    (fault,) = [f for f in x.truth["faults"] if f["kind"] == kind]
    return fault["start"]["ns"], fault["end"]["ns"]


@pytest.mark.parametrize(("fault", "lane", "kind"), SPANS)
def test_picture_spans_sit_at_the_truth_times(faulty: Extracted, fault: str, lane: str,
                                              kind: str) -> None:
    start_ns = int(faulty.attrs[names.ATTR_START_NS])
    t0, t1 = _truth(faulty, fault)
    period_s = 1.0 / RATES_HZ[lane] + 1e-6  # one period (and float rounding)
    # the data the picture is drawn from ...
    (lane_data,) = [ln for ln in health_lanes(health(faulty)) if ln.name == lane]
    (span,) = [s for s in lane_data.spans if s[2] == kind]
    assert abs(span[0] - t0) <= period_s * _NS and abs(span[1] - t1) <= period_s * _NS
    # ... and the bar the figure holds
    fig = health_figure(health(faulty), start_ns)
    (coll,) = [c for c in fig.axes[0].collections if c.get_gid() == f"{lane}:{kind}"]
    (path,) = coll.get_paths()
    box = path.get_extents()
    assert box.x0 == pytest.approx((t0 - start_ns) / _NS, abs=period_s)
    assert box.x1 == pytest.approx((t1 - start_ns) / _NS, abs=period_s)


def test_clock_jump_is_marked_where_it_happened(jumped: Extracted) -> None:
    start_ns = int(jumped.attrs[names.ATTR_START_NS])
    (fault,) = jumped.truth["faults"]
    fig = health_figure(health(jumped), start_ns)
    (marks,) = [ln for ln in fig.axes[0].lines if ln.get_gid() == "lidar:stamp_jump"]
    (x,) = marks.get_xdata()
    first = fault["messages"]["lidar"]["first"]["ns"]
    assert x == pytest.approx((first - start_ns) / _NS, abs=1 / RATES_HZ["lidar"])


def test_card_has_the_health_table_and_a_picture_per_recording(faulty: Extracted,
                                                               tmp_path: Path) -> None:
    dataset = tmp_path / "ds"
    shutil.copytree(faulty.dataset, dataset)
    result = write_card(dataset, n_preview=0, reread=False)
    text = result.readme.read_text(encoding="utf-8")
    assert "## Recording health" in text
    row = next(line for line in text.splitlines() if line.startswith(f"| {faulty.path.name} |")
               and "findings" in line)
    assert "4 findings: camera frozen 5.5 s at" in row and "| 3 |" in row  # 3 past fail
    pictures = sorted((dataset / names.CARD_DIR).glob("health-*.png"))
    assert len(pictures) == 1 and pictures[0].stat().st_size > 10_000
    assert f"]({names.CARD_DIR}/{pictures[0].name})" in text
