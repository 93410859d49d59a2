"""``export-model``: the ONNX model of every variant the ModelConfig offers gives the torch
model's probabilities on the synthetic test split (max abs difference under 1e-4), takes
the raw shard arrays, has a dynamic batch; the export refuses the variants it cannot
take, and says why."""

from __future__ import annotations

import json

import numpy as np
import pytest
from deploy_data import (
    is_heavy,
    model_variants,
    needs_deploy,
    save_model,
    split_arrays,
    variant_id,
)

from paad_data import names
from paad_data.errors import TrainingError

VARIANTS = model_variants()
TOLERANCE = 1e-4


def _supported(variant) -> bool:
    return variant.get("path_view", "camera") == "camera"


@pytest.fixture(scope="module")
def test_split(field):
    return split_arrays(field)


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_onnx_matches_torch_on_the_test_split(field, test_split, tmp_path, variant) -> None:
    needs_deploy()
    from paad_data.deploy.export import export_model
    from paad_data.deploy.runtime import OnnxModel
    from paad_data.model.checkpoint import load_checkpoint, predict

    checkpoint = save_model(tmp_path / "run", field, variant)
    if not _supported(variant):
        with pytest.raises(TrainingError, match=r"path view .* cannot be part of an ONNX graph"):
            export_model(checkpoint, tmp_path / "paad.onnx")
        assert not (tmp_path / "paad.onnx").exists()
        return
    done = export_model(checkpoint, tmp_path / "paad.onnx")
    assert done.max_abs_diff is not None and done.max_abs_diff < TOLERANCE
    model, _ = load_checkpoint(checkpoint)
    onnx = OnnxModel(tmp_path / "paad.onnx")
    n = len(test_split[names.ARR_LIDAR])
    assert n > 30
    # ResNet-sized trunks: the test split in batches of 16 (the whole of it); tiny: at once.
    step = 16 if is_heavy(variant) else n
    for start in range(0, n, step):
        batch = {k: v[start:start + step] for k, v in test_split.items()}
        want = predict(model, batch)
        got = onnx(batch)
        assert got.shape == want.shape == (len(batch[names.ARR_LIDAR]), names.HORIZON)
        assert float(np.max(np.abs(got - want))) < TOLERANCE, variant
    # Only the arrays the model reads are inputs of the graph.
    wanted = [names.ARR_IMAGE] if "camera" in variant["modalities"] else []
    wanted += [names.ARR_PATH_IMAGE] + ([names.ARR_LIDAR] if "lidar" in variant["modalities"]
                                        else [])
    assert onnx.inputs == wanted


def test_the_sidecar_and_the_graph(field, test_split, tmp_path) -> None:
    needs_deploy()
    import onnx

    from paad_data.config import ExtractConfig
    from paad_data.deploy.export import OPSET, export_model
    from paad_data.deploy.runtime import OnnxModel, read_sidecar
    from paad_data.replay.run import dataset_config

    variant = next(v for v in VARIANTS if "tiny" in v.values() and _supported(v)
                   and len(v["modalities"]) == 2)
    checkpoint = save_model(tmp_path / "run", field, variant)
    done = export_model(checkpoint, tmp_path / "m" / "paad.onnx")
    graph = onnx.load(str(done.model_file))
    assert max(o.version for o in graph.opset_import if o.domain in ("", "ai.onnx")) == OPSET
    shapes = {i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim]
              for i in graph.graph.input}
    assert shapes == {"image": ["batch", 240, 320, 3], "path_image": ["batch", 128, 320],
                      "lidar": ["batch", 1081]}
    types = {i.name: i.type.tensor_type.elem_type for i in graph.graph.input}
    assert types == {"image": onnx.TensorProto.UINT8, "path_image": onnx.TensorProto.UINT8,
                     "lidar": onnx.TensorProto.FLOAT}
    (output,) = graph.graph.output
    assert output.name == "probabilities"
    assert [d.dim_param or d.dim_value for d in output.type.tensor_type.shape.dim] == \
        ["batch", names.HORIZON]
    side = json.loads((tmp_path / "m" / "paad.onnx.json").read_text())
    assert side["inputs"] == [
        {"name": "image", "shape": ["batch", 240, 320, 3], "dtype": "uint8"},
        {"name": "path_image", "shape": ["batch", 128, 320], "dtype": "uint8"},
        {"name": "lidar", "shape": ["batch", 1081], "dtype": "float32"}]
    assert side["horizon"] == names.HORIZON and side["opset"] == OPSET
    import paad_data

    assert side["paad_data_version"] == paad_data.__version__
    stored = dataset_config(field.dataset)
    assert stored is not None
    assert read_sidecar(done.model_file).extraction_config() == stored
    assert ExtractConfig.from_dict(side["extraction_config"]) == stored
    # Any batch size, and the clipping inside the graph: NaN and inf are far, below 0 is 0.
    model = OnnxModel(done.model_file)
    for n in (1, 5):
        batch = {k: v[:n] for k, v in test_split.items()}
        assert model(batch).shape == (n, names.HORIZON)
    one = {k: v[:1].copy() for k, v in test_split.items()}
    far = dict(one, lidar=np.full_like(one["lidar"], 1.85))
    odd = dict(one, lidar=np.where(np.arange(1081) % 2 == 0, np.nan, np.inf)[None].astype(
        np.float32))
    near = dict(one, lidar=np.zeros_like(one["lidar"]))
    neg = dict(one, lidar=np.full_like(one["lidar"], -3.0))
    assert np.array_equal(model(far), model(odd))
    assert np.array_equal(model(near), model(neg))


def test_torchscript_has_the_same_contract(field, test_split, tmp_path) -> None:
    import torch

    from paad_data.deploy.export import export_model
    from paad_data.model.checkpoint import load_checkpoint, predict

    variant = next(v for v in VARIANTS if "tiny" in v.values() and _supported(v)
                   and len(v["modalities"]) == 2)
    checkpoint = save_model(tmp_path / "run", field, variant)
    done = export_model(checkpoint, tmp_path / "paad.ts", fmt="torchscript")
    side = json.loads((tmp_path / "paad.ts.json").read_text())
    assert side["model_format"] == "torchscript" and side["model_file"] == "paad.ts"
    loaded = torch.jit.load(str(done.model_file))
    model, _ = load_checkpoint(checkpoint)
    inputs = [i["name"] for i in side["inputs"]]
    got = loaded(*(torch.from_numpy(test_split[k]) for k in inputs)).detach().numpy()
    assert float(np.max(np.abs(got - predict(model, test_split)))) < TOLERANCE


def test_export_command(field, tmp_path, monkeypatch, capsys) -> None:
    needs_deploy()
    from paad_data.cli import main

    checkpoint = save_model(tmp_path / "run", field, next(
        v for v in VARIANTS if "tiny" in v.values() and _supported(v)))
    monkeypatch.setattr("sys.argv", ["paad-data", "export-model", str(checkpoint), "-o",
                                     str(tmp_path / "out" / "paad.onnx")])
    code = 0
    try:
        main.run()
    except SystemExit as exc:
        code = int(exc.code or 0)
    assert code == 0
    out = capsys.readouterr().out
    assert "paad.onnx" in out and "max abs difference" in out
    assert (tmp_path / "out" / "paad.onnx.json").is_file()


def test_missing_extra_names_it(field, tmp_path, monkeypatch) -> None:
    """Without onnx or onnxruntime the commands name the extra to install."""
    import builtins

    from paad_data.errors import MissingExtraError

    real_import = builtins.__import__

    def no_onnx(name, *args, **kwargs):
        if name.split(".")[0] in ("onnx", "onnxruntime"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_onnx)
    from paad_data.deploy.export import export_model
    from paad_data.deploy.runtime import OnnxModel

    checkpoint = save_model(tmp_path / "run", field, next(
        v for v in VARIANTS if "tiny" in v.values() and _supported(v)))
    with pytest.raises(MissingExtraError, match=r"pip install 'paad-data\[deploy\]'"):
        export_model(checkpoint, tmp_path / "paad.onnx")
    with pytest.raises(MissingExtraError, match=r"onnxruntime is not installed"):
        OnnxModel(tmp_path / "paad.onnx")
