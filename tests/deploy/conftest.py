"""Deploy-test fixtures: a synthetic field of two days (real recordings, extracted and split
by day by paad-data itself), so the exported models are checked on a real test split and
replayed on a real test day."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from deploy_data import Field, build_field


@pytest.fixture(scope="session")
def field(tmp_path_factory: pytest.TempPathFactory) -> Field:
    """Two 25 s days with failures; day 1 trains, day 2 is the test split."""
    return build_field(tmp_path_factory.mktemp("field"))


@dataclass(frozen=True)
class TinyModel:
    checkpoint: Path
    onnx: Path
    threshold: float  # a score threshold that raises alarms on the test day


@pytest.fixture(scope="session")
def tiny_model(field: Field, tmp_path_factory: pytest.TempPathFactory) -> TinyModel:
    """An untrained tiny PAAD "trained" on the field, exported; its threshold lies in the
    widest gap between the torch replay's scores near their 70th percentile, so alarms
    come and go and no score sits near it."""
    pytest.importorskip("onnxruntime", reason="onnxruntime is not installed "
                        "(pip install 'paad-data[deploy]')")
    from deploy_data import model_variants, save_model

    from paad_data.deploy.export import export_model
    from paad_data.replay.report import ReplaySettings
    from paad_data.replay.run import replay

    root = tmp_path_factory.mktemp("tiny")
    variant = next(v for v in model_variants() if "tiny" in v.values()
                   and v.get("path_view", "camera") == "camera" and len(v["modalities"]) == 2)
    checkpoint = save_model(root / "run", field, variant, seed=3)
    onnx = export_model(checkpoint, root / "paad.onnx").model_file
    probe = replay([field.test_recording], root / "probe", ReplaySettings(),
                   checkpoint=checkpoint)
    scores = np.sort(probe.results[0].detections["paad"].scores)
    scores = scores[np.isfinite(scores)]
    lo, hi = int(0.55 * len(scores)), int(0.85 * len(scores))
    gaps = np.diff(scores[lo:hi])
    k = lo + int(np.argmax(gaps))
    return TinyModel(checkpoint, onnx, float((scores[k] + scores[k + 1]) / 2))
