"""``replay --model paad.onnx`` runs onnxruntime and reports what the torch checkpoint's
replay reports on the synthetic test day: the same steps, alarms and counts."""

from __future__ import annotations

import json

import numpy as np
import pytest
from deploy_data import needs_deploy

from paad_data.replay.report import ReplaySettings
from paad_data.replay.run import replay


@pytest.fixture(scope="module")
def both(field, tiny_model, tmp_path_factory):
    needs_deploy()
    settings = ReplaySettings(threshold=tiny_model.threshold, baseline="lidar")
    out = tmp_path_factory.mktemp("replays")
    torch_run = replay([field.test_recording], out / "torch", settings,
                       checkpoint=tiny_model.checkpoint)
    onnx_run = replay([field.test_recording], out / "onnx", settings, model=tiny_model.onnx)
    return torch_run, onnx_run


def _counts(report):
    drop = {"timing", "path"}
    return {
        "settings": report["settings"], "total": report["total"],
        "recordings": [{k: v for k, v in r.items() if k not in drop}
                       for r in report["recordings"]],
    }


def test_the_onnx_report_equals_the_torch_report(both) -> None:
    torch_run, onnx_run = both
    a, b = _counts(torch_run.report), _counts(onnx_run.report)
    assert a == b
    paad = a["total"]["paad"]
    # Not a trivial equality: the test day has disengagements, the threshold alarms.
    assert paad["disengagements"] >= 1 and paad["alarms"] >= 2, paad
    saved = json.loads(onnx_run.report_json.read_text())
    assert saved["model"] == str(onnx_run.report["model"]) and saved["checkpoint"] is None


def test_the_steps_agree(both) -> None:
    torch_run, onnx_run = both
    t, o = torch_run.results[0], onnx_run.results[0]
    assert np.array_equal(t.trace.tick_ns, o.trace.tick_ns)
    assert np.array_equal(t.trace.status, o.trace.status)
    scored = t.trace.scored
    assert scored.sum() > 100
    diff = np.abs(t.trace.probabilities[scored] - o.trace.probabilities[scored])
    assert float(diff.max()) < 1e-4
    for name in ("paad", "lidar"):
        assert np.array_equal(t.detections[name].alarms, o.detections[name].alarms)


def test_replay_refuses_two_models(field, tiny_model, tmp_path) -> None:
    from paad_data.errors import TrainingError, UsageError

    with pytest.raises(UsageError, match="give one model, not both"):
        replay([field.test_recording], tmp_path / "o", ReplaySettings(),
               checkpoint=tiny_model.checkpoint, model=tiny_model.onnx)
    with pytest.raises(TrainingError, match="no such model file"):
        replay([field.test_recording], tmp_path / "o", ReplaySettings(),
               model=tmp_path / "none.onnx")


def test_the_replay_command_with_a_model_and_an_mcap(field, tiny_model, tmp_path, monkeypatch,
                                                     capsys) -> None:
    needs_deploy()
    from paad_data.cli import main

    monkeypatch.setenv("COLUMNS", "200")
    monkeypatch.setattr("sys.argv", [
        "paad-data", "replay", str(field.test_recording), "--model", str(tiny_model.onnx),
        "--threshold", str(tiny_model.threshold), "--mcap", str(tmp_path / "day.mcap"),
        "-o", str(tmp_path / "out")])
    code = 0
    try:
        main.run()
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "day.mcap" in out.out and "paad" in out.out
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["model"] == str(tiny_model.onnx)
    assert report["outputs"]["mcap"] == [str(tmp_path / "day.mcap")]
    assert (tmp_path / "day.mcap").stat().st_size > 100_000
