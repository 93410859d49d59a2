"""An exported model run by onnxruntime, with no torch: its sidecar read, its session
opened, and batches of shard-like arrays in, failure probabilities (B, T) out."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data.config import ExtractConfig
from paad_data.errors import MissingExtraError, TrainingError
from paad_data.paths import require_file

DEPLOY_EXTRA = "deploy"


def sidecar_of(model_path: Path) -> Path:
    """The sidecar beside an exported model: ``paad.onnx`` -> ``paad.onnx.json``."""
    return model_path.with_name(model_path.name + ".json")


@dataclass(frozen=True)
class Sidecar:
    """What ``export-model`` wrote beside the model (see ``export.write_sidecar``)."""

    path: Path
    data: dict[str, Any]

    @property
    def inputs(self) -> list[str]:
        return [str(i["name"]) for i in self.data["inputs"]]

    @property
    def horizon(self) -> int:
        return int(self.data["horizon"])

    def extraction_config(self) -> ExtractConfig | None:
        """The extraction config the model was trained on (None if its dataset had none)."""
        data = self.data.get("extraction_config")
        if not isinstance(data, dict):
            return None
        return ExtractConfig.from_dict(data, source=f"{self.path} (extraction_config)")


def read_sidecar(model_path: Path) -> Sidecar:
    """The sidecar of ``model_path``; a ``TrainingError`` naming the file if it is missing
    or not one of ``export-model``'s."""
    path = sidecar_of(model_path)
    require_file(model_path, "a model file",
                 inside=[p.name for p in sorted(model_path.glob("*.onnx"))],
                 hint="write one with `paad-data export-model RUN/best.pt -o paad.onnx`")
    if not model_path.is_file():
        raise TrainingError(f"{model_path}: no such model file; write one with "
                            "`paad-data export-model RUN/best.pt -o paad.onnx`")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TrainingError(f"{model_path}: its sidecar {path.name} is missing; export the "
                            "model again with `paad-data export-model`") from None
    except (OSError, ValueError) as err:
        raise TrainingError(f"{path}: not a readable sidecar: {err}") from err
    if not isinstance(data, dict) or "inputs" not in data or "horizon" not in data:
        raise TrainingError(f"{path}: not the sidecar of a paad-data export")
    return Sidecar(path, data)


ZIP_MAGIC = b"PK\x03\x04"  # TorchScript files and torch.save files are zip archives


def check_onnx_file(path: Path, sidecar: Sidecar) -> None:
    """A ``TrainingError`` saying what ``path`` is when it is not an ONNX file: a
    TorchScript export (its sidecar says so) or another torch file (a zip archive)."""
    fmt = sidecar.data.get("model_format", "onnx")
    try:
        with path.open("rb") as f:
            head = f.read(4)
    except OSError as err:
        raise TrainingError(f"{path}: cannot be read ({err.strerror or err})") from None
    if fmt == "torchscript" or head == ZIP_MAGIC:
        what = ("a TorchScript file (export-model --torchscript)" if fmt == "torchscript"
                else "a torch file (a zip archive)")
        raise TrainingError(f"{path}: {what}, not ONNX, which is all onnxruntime runs: give "
                            "the ONNX file of `paad-data export-model RUN_DIR/best.pt` "
                            "(without --torchscript); replay also runs a checkpoint "
                            "(--checkpoint)")


def import_onnxruntime() -> Any:
    """onnxruntime, or a ``MissingExtraError`` naming the ``[deploy]`` extra."""
    try:
        import onnxruntime
    except ImportError:
        raise MissingExtraError("onnxruntime", DEPLOY_EXTRA) from None
    return onnxruntime


class OnnxModel:
    """An exported PAAD in an onnxruntime session on the CPU. ``run`` (or calling it)
    takes a batch of shard-like arrays, as ``replay``'s predictor does, and returns the
    (B, T) failure probabilities; keys the model does not read are ignored."""

    def __init__(self, path: Path, *, threads: int | None = 1,
                 sidecar: Sidecar | None = None) -> None:
        ort = import_onnxruntime()
        self.path = path
        self.sidecar = read_sidecar(path) if sidecar is None else sidecar
        check_onnx_file(path, self.sidecar)
        options = ort.SessionOptions()
        if threads is not None:
            options.intra_op_num_threads = threads
            options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(path), sess_options=options,
                                                providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime's own errors for a foreign file
            text = " ".join(str(err).split())
            raise TrainingError(f"{path}: not an ONNX model onnxruntime can load ({text[:200]})"
                                "; give an ONNX file of `paad-data export-model`") from err
        graph = [i.name for i in self.session.get_inputs()]
        if graph != self.sidecar.inputs:
            raise TrainingError(f"{path}: its inputs {graph} are not the sidecar's "
                                f"{self.sidecar.inputs}; export the model again")
        self._dtypes = {str(i["name"]): np.dtype(i["dtype"]) for i in self.sidecar.data["inputs"]}
        self.horizon = self.sidecar.horizon

    @property
    def inputs(self) -> list[str]:
        return self.sidecar.inputs

    def run(self, batch: Mapping[str, npt.ArrayLike]) -> npt.NDArray[np.float32]:
        feed = {}
        for key in self.inputs:
            if key not in batch:
                raise TrainingError(f"{self.path}: the batch lacks {key!r}, which this model "
                                    "reads")
            feed[key] = np.ascontiguousarray(np.asarray(batch[key]), dtype=self._dtypes[key])
        (out,) = self.session.run(None, feed)
        return np.asarray(out, dtype=np.float32)

    def __call__(self, batch: Mapping[str, npt.ArrayLike]) -> npt.NDArray[np.float32]:
        return self.run(batch)
