"""``export-model``'s refusals, each one line with its exit code and nothing left behind:
an opset outside the range that exports every variant, an exporter failure (torch's IR
dump kept off stdout), output paths that cannot be written, a failed check."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from deploy_data import needs_deploy

from paad_data.errors import TrainingError, UsageError


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A tiny camera+LiDAR PAAD with attention fusion: the variant needing the highest
    lowest opset (14, for scaled_dot_product_attention)."""
    from paad_data.model.checkpoint import save_checkpoint
    from paad_data.model.network import PAAD, ModelConfig
    from paad_data.model.train_config import TrainConfig

    torch.manual_seed(0)
    root = tmp_path_factory.mktemp("run")
    config = TrainConfig(dataset=root / "gone", split=root / "gone",
                         model=ModelConfig(arch="tiny", fusion="attention"))
    return save_checkpoint(root / "best.pt", PAAD(config.model), config, epoch=1, metrics={})


def _left(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.name.startswith(".tmp-"))


def test_the_opset_range_is_what_exports(cli, checkpoint, tmp_path) -> None:
    needs_deploy()
    from paad_data.deploy.export import MIN_OPSET, OPSET, export_model

    assert (MIN_OPSET, OPSET) == (14, 20)
    for opset in (7, 13, 21):
        code, stdout, stderr = cli("export-model", checkpoint, "--opset", opset, "-o",
                                   tmp_path / "m.onnx")
        assert code == 2 and stdout == ""
        assert stderr.strip() == (f"paad-data: error: --opset {opset}: give 14 to 20 (below 14 "
                                  "the exporter has no form of this model's operators; above "
                                  "20 the TorchScript-based exporter writes none)")
    done = export_model(checkpoint, tmp_path / "m14.onnx", opset=14)
    assert done.max_abs_diff is not None and done.max_abs_diff < 1e-4
    assert not (tmp_path / "m.onnx").exists() and not _left(tmp_path)


def test_an_exporter_failure_is_one_line_and_prints_nothing(checkpoint, tmp_path,
                                                            capfd) -> None:
    needs_deploy()
    from paad_data.deploy import export
    from paad_data.model.checkpoint import load_checkpoint

    model, _ = load_checkpoint(checkpoint)
    inputs = export.model_inputs(model.config)
    wrapper = export.RawInputModel(model, inputs).eval()
    batch = export.example_batch(inputs)
    tensors = tuple(torch.from_numpy(batch[k]) for k in inputs)
    capfd.readouterr()
    with pytest.raises(TrainingError) as caught:
        export._export_onnx(wrapper, tensors, inputs, tmp_path / "m.onnx", 13)
    text = str(caught.value)
    assert "\n" not in text and text.startswith("--opset 13: the ONNX exporter cannot write")
    assert "scaled_dot_product_attention" in text and "try the default --opset 20" in text
    out, _ = capfd.readouterr()
    assert "graph(" not in out and out == ""


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
@pytest.mark.parametrize("where", ["folder", "under a file", "unwritable"])
def test_an_unwritable_output_is_a_usage_error(cli, checkpoint, tmp_path, monkeypatch, fmt,
                                               where) -> None:
    needs_deploy()
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    out = {"folder": Path("adir"), "under a file": Path("afile") / "paad.onnx",
           "unwritable": Path("/proc/paad.onnx")}[where]
    monkeypatch.chdir(tmp_path)
    extra = ["--torchscript"] if fmt == "torchscript" else []
    code, stdout, stderr = cli("export-model", checkpoint, *extra, "-o", out)
    assert code == 2 and stdout == "", stderr
    assert len(stderr.strip().splitlines()) == 1 and f"error: -o {out}: " in stderr
    want = {"folder": "is a folder", "under a file": "afile is a file, not a folder",
            "unwritable": "cannot write in /proc"}[where]
    assert want in stderr and "Traceback" not in stderr
    assert not _left(tmp_path) and not list((tmp_path / "adir").iterdir())
    assert (tmp_path / "afile").read_text() == ""


def test_a_failed_check_writes_nothing(checkpoint, tmp_path, monkeypatch) -> None:
    needs_deploy()
    from paad_data.deploy import export

    monkeypatch.setattr(export, "_verify", lambda *a, **k: 0.5)
    with pytest.raises(TrainingError, match=r"differs from the checkpoint's by 0\.5"):
        export.export_model(checkpoint, tmp_path / "m.onnx")
    assert list(tmp_path.iterdir()) == []


def test_a_bev_model_is_refused_as_the_checkpoints_fault(tmp_path) -> None:
    """No option makes a BEV model exportable: the checkpoint's class (12), not usage."""
    from paad_data.deploy.export import export_model
    from paad_data.model.checkpoint import save_checkpoint
    from paad_data.model.network import PAAD, ModelConfig
    from paad_data.model.train_config import TrainConfig

    config = TrainConfig(dataset=tmp_path / "gone", split=tmp_path / "gone",
                         model=ModelConfig(arch="tiny", path_view="bev"))
    bev = save_checkpoint(tmp_path / "bev.pt", PAAD(config.model), config, epoch=1,
                          metrics={})
    with pytest.raises(TrainingError, match=r"bev\.pt: a model with the bev path view .* "
                       "cannot be part of an ONNX graph") as caught:
        export_model(bev, tmp_path / "m.onnx")
    assert not isinstance(caught.value, UsageError) and caught.value.exit_code == 12
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bev.pt"]


def test_the_verification_names_the_output_not_its_temporary(checkpoint, tmp_path,
                                                             monkeypatch, caplog) -> None:
    needs_deploy()
    import logging

    from paad_data.deploy import runtime
    from paad_data.deploy.export import export_model
    from paad_data.errors import MissingExtraError

    def refuse(path, **_):
        raise TrainingError(f"{path}: not an ONNX model onnxruntime can load (test)")

    monkeypatch.setattr(runtime, "OnnxModel", refuse)
    out = tmp_path / "m.onnx"
    with pytest.raises(TrainingError) as caught:
        export_model(checkpoint, out)
    assert str(caught.value).startswith(f"{out}: not an ONNX model")
    assert ".tmp-" not in str(caught.value) and not out.exists() and not _left(tmp_path)

    def missing() -> None:
        raise MissingExtraError("onnxruntime", "deploy")

    monkeypatch.setattr(runtime, "import_onnxruntime", missing)
    with caplog.at_level(logging.WARNING):
        done = export_model(checkpoint, out)
    assert done.max_abs_diff is None and out.is_file()
    assert f"{out}: onnxruntime is not installed; the export was not verified" in caplog.text
