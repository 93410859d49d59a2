"""Replay of a recording whose every message time is known, with a stub model whose
outputs are known per step: the steps, alarms, disengagements and counts, exactly.

Most tests replay with the receive rule (``sampling.select = "receive"``: a step takes
what has arrived by its time, as an onboard node does); one checks the stamp rule."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from replay_bags import FORWARD, PARTIAL_BEAMS, T0, Spec, write_bag
from replay_recount import read_scores, recount

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.errors import TopicError, UsageError
from paad_data.replay.report import ReplaySettings
from paad_data.replay.run import replay
from paad_data.replay.stream import (
    MANUAL,
    MISSING_INPUT,
    NO_MODE,
    SCORED,
    Pacer,
    StreamSettings,
    stream_recording,
)

sys.path.insert(0, str(Path(__file__).parents[1] / "viz"))
from figure_files import FORMATS, check_figure_file

RECEIVE = dataclasses.replace(
    ExtractConfig(), sampling=dataclasses.replace(ExtractConfig().sampling, select="receive"))
STEP_NS = 100_000_000
N_STEPS = 202  # the last message is received at 20.0017 s: steps 0 .. 20.1 s
# Steps (k: at k x 100 ms) where the stub predicts failure at every horizon step.
HOT = {5, 6, 7,  # an alarm at 0.7 s, 5.3 s before the first disengagement: false
       20, 21,  # two in a row: no alarm
       45, 46, 47,  # an alarm at 4.7 s: detects the disengagement at 6.0 s, 1.3 s ahead
       59, 60, *range(75, 82),  # two before manual, six manual, one after: reset, no alarm
       165, 166, 167}  # an alarm at 16.7 s: false (no disengagement after it)


class Stub:
    """Known outputs per step, and a record of the steps it was asked about."""

    def __init__(self) -> None:
        self.seen: list[int] = []
        self.batches: list[int] = []

    def __call__(self, batch):
        k = np.rint((batch[names.ARR_STAMP] - T0) / STEP_NS).astype(int)
        assert batch[names.ARR_IMAGE].shape == (len(k), 240, 320, 3)
        assert batch[names.ARR_PATH_IMAGE].shape == (len(k), 128, 320)
        assert batch[names.ARR_LIDAR].shape == (len(k), 1081)
        self.seen += k.tolist()
        self.batches.append(len(k))
        out = np.zeros((len(k), names.HORIZON), np.float32)
        out[np.isin(k, list(HOT))] = 1.0
        return out


def _steps_s(times_ns) -> list[float]:
    return [round((int(t) - T0) / 1e9, 3) for t in times_ns]


@pytest.fixture(scope="module")
def replayed(known_bag, tmp_path_factory):
    stub = Stub()
    out = tmp_path_factory.mktemp("out")
    result = replay([known_bag], out, ReplaySettings(baseline="lidar"), predictor=stub,
                    config=RECEIVE)
    return stub, result


def test_steps_and_modes(replayed) -> None:
    stub, result = replayed
    trace = result.results[0].trace
    assert len(trace.tick_ns) == N_STEPS
    assert (np.diff(trace.tick_ns) == STEP_NS).all() and trace.tick_ns[0] == T0
    expected = np.full(N_STEPS, SCORED)
    expected[0] = NO_MODE  # no drive-mode message yet
    expected[61:81] = MANUAL  # step k sees mode message k - 1: manual 6.0 .. 7.9 s
    expected[141:161] = MANUAL
    assert trace.status.tolist() == expected.tolist()
    assert stub.seen == np.flatnonzero(expected == SCORED).tolist()  # only scored steps
    assert max(stub.batches) == 32


def test_the_stamp_rule_takes_messages_stamped_by_the_step(known_bag) -> None:
    stub = Stub()
    trace = stream_recording(known_bag, ExtractConfig(), stub, StreamSettings())
    expected = np.full(N_STEPS, SCORED)
    expected[0] = MISSING_INPUT  # mode 0 is stamped at 0 s, the first frame at 5 ms
    expected[60:80] = MANUAL  # step k takes mode message k, stamped at its time
    expected[140:160] = MANUAL
    assert trace.status.tolist() == expected.tolist()
    assert stub.seen == np.flatnonzero(expected == SCORED).tolist()
    # A disengagement is seen by the first step after its message arrived, either way.
    assert trace.disengagement_row.tolist() == [61, 141]


def test_alarms_disengagements_and_counts(replayed) -> None:
    _, result = replayed
    r = result.results[0]
    assert _steps_s(r.trace.disengagements_ns) == [6.0, 14.0]
    assert r.trace.disengagement_row.tolist() == [61, 141]
    model = r.detections["paad"]
    assert _steps_s(r.trace.tick_ns[model.alarms]) == [0.7, 4.7, 16.7]
    m = model.matching
    assert (m.n_disengagements, m.n_detected, m.n_missed, m.n_false) == (2, 1, 1, 2)
    assert m.false_alarm.tolist() == [True, False, True]
    assert m.lead_ns[m.detected].tolist() == [1_300_000_000]
    assert np.allclose(model.scores[list(HOT - set(range(61, 81)))], 1.0)


def test_lidar_baseline(replayed) -> None:
    _, result = replayed
    r = result.results[0]
    blocked = r.trace.blocked
    # Scans stamped 10.0 .. 10.5 s are seen by the steps 10.1 .. 10.5 s.
    assert np.flatnonzero(blocked == 1.0).tolist() == list(range(101, 106))
    partial = PARTIAL_BEAMS / (FORWARD.stop - FORWARD.start)
    assert np.flatnonzero(np.isclose(blocked, partial)).tolist() == list(range(111, 116))
    assert np.isnan(blocked[r.trace.status != SCORED]).all()
    lidar = r.detections["lidar"]
    assert _steps_s(r.trace.tick_ns[lidar.alarms]) == [10.3]
    m = lidar.matching
    assert (m.n_detected, m.n_missed, m.n_false) == (1, 1, 0)
    assert m.lead_ns[m.detected].tolist() == [3_700_000_000]


def test_report_matches_a_recount_of_scores_csv(replayed) -> None:
    _, result = replayed
    report = json.loads(result.report_json.read_text())
    rows = read_scores(result.scores_csv)
    assert list(rows) == ["known.bag"]
    assert len(rows["known.bag"]) == N_STEPS
    rec = report["recordings"][0]
    for detector in ("paad", "lidar"):
        again = recount(rows["known.bag"], detector, threshold=0.5, consecutive=3, window_s=5.0)
        counts = rec["detectors"][detector]
        for key in ("disengagements", "detected", "missed", "false_detections", "alarms",
                    "lead_times_s", "alarms_ns"):
            assert counts[key] == again[key], (detector, key)
        assert rec["disengagements_ns"] == again["disengagements_ns"]
        assert report["total"][detector]["detected"] == again["detected"]
    assert report["total"]["paad"]["detected_minus_false"] == -1
    assert report["total"]["lidar"]["detected_minus_false"] == 1
    assert report["outputs"]["timelines"] == ["timelines/known.bag.png"]


def test_timeline_figure_shows_the_events(replayed) -> None:
    from matplotlib.figure import Figure

    from paad_data.replay.figure import timeline_figure

    _, result = replayed
    check_figure_file(result.timelines[0])
    fig = timeline_figure(result.results[0], ReplaySettings(baseline="lidar"))
    assert isinstance(fig, Figure)
    score_ax, events = fig.axes
    assert score_ax.get_ylim() == (-0.02, 1.03)  # a score bounded by 1, no more headroom
    assert events.get_xlim() == pytest.approx((0.0, 20.0017), abs=1e-3)
    verticals = [line.get_xdata()[0] for line in score_ax.lines
                 if len(line.get_xdata()) == 2 and line.get_xdata()[0] == line.get_xdata()[1]]
    assert sorted(round(float(x), 1) for x in verticals) == [6.0, 14.0]  # disengagements
    manual = [p.get_x() for p in score_ax.patches]  # the manual periods, shaded
    assert sorted(round(float(x), 1) for x in manual) == [6.0, 14.0]

    def marks(label: str) -> list[float]:
        (line,) = [ln for ln in events.lines if ln.get_label() == label]
        return [round(float(x), 1) for x in line.get_xdata()]

    assert marks("disengagement, detected") == [6.0]
    assert marks("disengagement, missed") == [14.0]
    assert marks("PAAD alarm") == [4.7]
    assert marks("PAAD alarm, false") == [0.7, 16.7]
    assert marks("LiDAR baseline alarm") == [10.3]


@pytest.mark.parametrize("fmt", FORMATS)
def test_timelines_in_every_format(known_bag, tmp_path, fmt) -> None:
    result = replay([known_bag], tmp_path, ReplaySettings(), predictor=Stub(),
                    figure_format=fmt)
    assert [p.name for p in result.timelines] == [f"known.bag.{fmt}"]
    check_figure_file(result.timelines[0])
    report = json.loads(result.report_json.read_text())
    assert report["outputs"]["timelines"] == [f"timelines/known.bag.{fmt}"]


def test_batches_give_the_step_by_step_results(tmp_path) -> None:
    """The real (untrained, tiny) model: batching steps changes nothing."""
    import torch

    from paad_data.model.checkpoint import predict
    from paad_data.model.network import PAAD, ModelConfig

    torch.manual_seed(0)
    model = PAAD(ModelConfig(arch="tiny")).eval()
    short = write_bag(tmp_path / "short.bag", Spec(duration_s=2.5, manual=[(1.0, 1.5)]))

    def run(batch_size: int):
        settings = StreamSettings(batch_size=batch_size)
        return stream_recording(short, RECEIVE, lambda b: predict(model, b),
                                settings).probabilities

    one, many = run(1), run(8)
    scored = ~np.isnan(one[:, 0])
    assert scored.sum() == 27 - 1 - 5  # steps 0 .. 2.6 s; no mode at 0 s; manual 1.1 .. 1.5 s
    assert np.allclose(one[scored], many[scored], atol=1e-6)
    assert np.array_equal(np.isnan(one), np.isnan(many))


def test_realtime_paces_to_the_recording(known_bag) -> None:
    now = [0.0]
    slept: list[float] = []

    def sleep(seconds: float) -> None:
        slept.append(seconds)
        now[0] += seconds

    stub = Stub()
    trace = stream_recording(known_bag, RECEIVE, stub, StreamSettings(realtime=True),
                             pacer=Pacer(clock=lambda: now[0], sleep=sleep))
    assert trace.timing.paced_s == pytest.approx((N_STEPS - 1) * 0.1)
    assert len(slept) == N_STEPS - 1 and all(s == pytest.approx(0.1) for s in slept)
    assert set(stub.batches) == {1}  # one step at a time, as onboard


def test_bad_settings_and_recordings(known_bag, tmp_path) -> None:
    with pytest.raises(UsageError, match=r"--threshold 1\.5"):
        replay([known_bag], tmp_path, ReplaySettings(threshold=1.5), predictor=Stub())
    with pytest.raises(UsageError, match="--baseline radar"):
        ReplaySettings(baseline="radar").check()
    with pytest.raises(UsageError, match="--checkpoint"):
        replay([known_bag], tmp_path, ReplaySettings())
    no_mode = write_bag(tmp_path / "no_mode.bag", Spec(duration_s=1.0, with_mode=False))
    with pytest.raises(TopicError, match="/terrasentia/nav_mode"):
        replay([no_mode], tmp_path / "out", ReplaySettings(), predictor=Stub())
    assert not (tmp_path / "out" / names.REPLAY_REPORT_FILE).exists()


def test_a_truncated_recording_warns_once_and_its_report_says_so(known_bag, tmp_path,
                                                                  caplog) -> None:
    """The reading's warnings (here: the cut) are in report.json per recording, and logged
    once, though ``--mcap`` reads the recording a second time."""
    data = known_bag.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    with caplog.at_level("WARNING"):
        result = replay([cut, known_bag], tmp_path / "out", ReplaySettings(), predictor=Stub(),
                        config=RECEIVE, mcap=tmp_path / "mcap")
    report = json.loads(result.report_json.read_text())
    by_name = {r["name"]: r for r in report["recordings"]}
    first, second = by_name["cut.bag"], by_name["known.bag"]
    assert [w.split(":")[0] for w in first["warnings"]] == ["truncated"]
    assert second["warnings"] == []
    logged = [r.getMessage() for r in caplog.records if "truncated" in r.getMessage()]
    assert len(logged) == 1 and first["warnings"][0] in logged[0]
    assert result.mcaps and all(p.is_file() for p in result.mcaps)
