"""``paad-data export-model``: a checkpoint's model as an ONNX (or TorchScript) file that
takes the raw arrays as the shards hold them, and its JSON sidecar.

The exported graph holds the normalisation that training applied
(``paad_data.model.augment.prepare``): the image's ImageNet mean and std, the path image
scaled to [0, 1], the LiDAR clipped to [0, 1.85] m (NaN as far) and divided by 1.85; and
the sigmoid. So a deployment feeds ``image`` uint8 (B, 240, 320, 3) RGB, ``path_image``
uint8 (B, 128, 320) and ``lidar`` float32 (B, 1081) metres, and gets the failure
probabilities (B, T). Inputs the model does not read (a one-modality model) are not
inputs of the graph; the sidecar lists those it has.

The model is used through its public contract only: ``load_checkpoint`` gives the module
and its ``config``, and the module maps ``Inputs`` to an output whose ``logits`` are the
T failure logits, as ``checkpoint.predict`` calls it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

import paad_data
from paad_data import names
from paad_data.deploy.runtime import sidecar_of
from paad_data.errors import MissingExtraError, TrainingError, UsageError
from paad_data.model.augment import IMAGENET_MEAN, IMAGENET_STD, LIDAR_MAX_M, Inputs
from paad_data.model.checkpoint import load_checkpoint
from paad_data.store.atomic import check_output_file, write_output

log = logging.getLogger(__name__)

SIDECAR_FORMAT = 1
OPSET = 20  # the highest the TorchScript-based exporter writes; onnxruntime >= 1.17 runs it
MIN_OPSET = 14  # the lowest that exports every variant: attention fusion needs 14
OUTPUT = "probabilities"
BATCH = "batch"
FORMATS = ("onnx", "torchscript")
# Every input a model may read, in the graph's order: (shape after the batch, dtype).
INPUT_SPECS: dict[str, tuple[tuple[int, ...], str]] = {
    names.ARR_IMAGE: ((names.IMAGE_H, names.IMAGE_W, 3), "uint8"),
    names.ARR_PATH_IMAGE: ((names.PATH_IMAGE_H, names.IMAGE_W), "uint8"),
    names.ARR_LIDAR: ((names.N_LIDAR_BEAMS,), "float32"),
}


def model_inputs(config: Any) -> list[str]:
    """The raw arrays a model reads, in the graph's order; the export's refusal (a
    ``TrainingError`` naming the variant: the model, not an option, is what cannot be
    exported) for a model it cannot take raw arrays for."""
    view = getattr(config, "path_view", "camera")
    if view != "camera":
        raise TrainingError(
            f"a model with the {view} path view reads the plan's points (path_xy) "
            "through a Pillow drawing that cannot be part of an ONNX graph; export a model "
            "trained with the camera path view")
    modalities = tuple(getattr(config, "modalities", ("camera", "lidar")))
    keys = [names.ARR_IMAGE] if "camera" in modalities else []
    keys.append(names.ARR_PATH_IMAGE)
    keys += [names.ARR_LIDAR] if "lidar" in modalities else []
    return keys


class RawInputModel(nn.Module):
    """The model with the training normalisation in front and the sigmoid behind: raw
    arrays in (those of ``inputs``, in that order), probabilities (B, T) out."""

    image_scale: torch.Tensor
    image_shift: torch.Tensor

    def __init__(self, model: nn.Module, inputs: list[str]) -> None:
        super().__init__()
        self.model = model
        self.inputs = list(inputs)
        std = torch.tensor(IMAGENET_STD, dtype=torch.float32).view(1, 3, 1, 1)
        mean = torch.tensor(IMAGENET_MEAN, dtype=torch.float32).view(1, 3, 1, 1)
        self.register_buffer("image_scale", 1.0 / (255.0 * std))
        self.register_buffer("image_shift", mean / std)
        self.camera = names.ARR_IMAGE in self.inputs
        self.lidar = names.ARR_LIDAR in self.inputs

    def forward(self, *arrays: torch.Tensor) -> torch.Tensor:
        given = dict(zip(self.inputs, arrays, strict=True))
        path = given[names.ARR_PATH_IMAGE].unsqueeze(1).float() * (1.0 / 255.0)
        n = path.shape[0]
        if self.camera:
            raw = given[names.ARR_IMAGE].permute(0, 3, 1, 2).float()
            image = raw * self.image_scale - self.image_shift
        else:
            image = path.new_zeros((n, 3, 1, 1))
        if self.lidar:
            ranges = given[names.ARR_LIDAR].float()
            ranges = torch.where(torch.isnan(ranges), torch.full_like(ranges, LIDAR_MAX_M),
                                 ranges)
            lidar = ranges.clamp(0.0, LIDAR_MAX_M) * (1.0 / LIDAR_MAX_M)
        else:
            lidar = path.new_zeros((n, names.N_LIDAR_BEAMS))
        logits = self.model(Inputs(image=image, path=path, lidar=lidar)).logits
        return torch.sigmoid(logits.float())


@dataclass(frozen=True)
class Exported:
    model_file: Path
    sidecar: Path
    format: str
    inputs: list[str]
    max_abs_diff: float | None  # the exported model against torch on a random batch


def example_batch(inputs: list[str], batch: int = 2, seed: int = 0
                  ) -> dict[str, npt.NDArray[Any]]:
    """Random raw arrays of the graph's inputs (LiDAR with a NaN, an inf and a negative
    range, so the clipping is exercised)."""
    rng = np.random.default_rng(seed)
    out: dict[str, npt.NDArray[Any]] = {}
    for key in inputs:
        shape, dtype = INPUT_SPECS[key]
        if dtype == "uint8":
            out[key] = rng.integers(0, 256, (batch, *shape), dtype=np.uint8)
        else:
            ranges = rng.uniform(0.0, 3.0, (batch, *shape)).astype(np.float32)
            ranges[:, :3] = (np.nan, np.inf, -1.0)
            out[key] = ranges
    return out


def export_model(checkpoint: Path, output: Path, *, fmt: str = "onnx", opset: int = OPSET,
                 verify: bool = True) -> Exported:
    """Write ``output`` (ONNX, or TorchScript with ``fmt="torchscript"``) and its sidecar
    for the model of ``checkpoint``; with ``verify``, run the written file on a random
    batch and compare it with the torch model (raising if they differ by 1e-4 or more)."""
    if fmt not in FORMATS:
        raise UsageError(f"format {fmt!r}: use one of {', '.join(FORMATS)}")
    if fmt == "onnx":
        check_opset(opset)
    file_name = "paad.onnx" if fmt == "onnx" else "paad.ts"
    check_output_file(output, example=file_name)
    check_output_file(sidecar_of(output))
    model, train_config = load_checkpoint(checkpoint)
    try:
        inputs = model_inputs(model.config)
    except TrainingError as err:
        raise TrainingError(f"{checkpoint}: {err}") from None
    wrapper = RawInputModel(model, inputs).eval()
    example = example_batch(inputs)
    tensors = tuple(torch.from_numpy(example[k]) for k in inputs)
    horizon = int(model.config.horizon)
    checked: list[float | None] = [None]

    def write(tmp: Path) -> None:  # the model and its check, before it replaces output
        if fmt == "onnx":
            _export_onnx(wrapper, tensors, inputs, tmp, opset)
        else:
            _export_torchscript(wrapper, tensors, tmp)
        try:
            diff = _verify(wrapper, tmp, fmt, inputs, horizon, name=output) if verify else None
        except TrainingError as err:  # named by the file it becomes, not the temporary
            raise TrainingError(str(err).replace(str(tmp), str(output))) from None
        if diff is not None and not diff < 1e-4:
            raise TrainingError(f"{output}: the exported model differs from the checkpoint's "
                                f"by {diff:.3g} (max abs) on a random batch; nothing written")
        checked[0] = diff

    write_output(output, write, example=file_name)
    diff = checked[0]
    sidecar = write_sidecar(output, fmt=fmt, opset=opset if fmt == "onnx" else None,
                            inputs=inputs, checkpoint=checkpoint, train_config=train_config,
                            horizon=horizon, max_abs_diff=diff)
    return Exported(output, sidecar, fmt, inputs, diff)


def check_opset(opset: int) -> None:
    """A ``UsageError`` for an opset outside ``MIN_OPSET``..``OPSET``."""
    if not MIN_OPSET <= opset <= OPSET:
        raise UsageError(f"--opset {opset}: give {MIN_OPSET} to {OPSET} (below {MIN_OPSET} "
                         "the exporter has no form of this model's operators; above "
                         f"{OPSET} the TorchScript-based exporter writes none)")


def _export_onnx(wrapper: nn.Module, tensors: tuple[torch.Tensor, ...], inputs: list[str],
                 out: Path, opset: int) -> None:
    try:
        import onnx
    except ImportError:
        raise MissingExtraError("onnx", "deploy") from None
    axes = {name: {0: BATCH} for name in inputs} | {OUTPUT: {0: BATCH}}
    # Traced with gradients on: in no-grad mode nn.MultiheadAttention takes its fused fast
    # path, an operator ONNX does not have; with them it runs the plain matrix products.
    # What the exporter prints (a graph dump on failure) goes to the log, not stdout.
    try:
        with torch.enable_grad(), _stdout_to_log("the ONNX exporter"):
            torch.onnx.export(wrapper, tensors, str(out), input_names=inputs,
                              output_names=[OUTPUT], dynamic_axes=axes, opset_version=opset,
                              dynamo=False)
        onnx.checker.check_model(str(out))
    except OSError:  # the disk, not the model: the caller's "cannot be written" says so
        raise
    except Exception as err:  # the exporter's and checker's own errors, of many kinds
        hint = f"; try the default --opset {OPSET}" if opset != OPSET else ""
        raise TrainingError(f"--opset {opset}: the ONNX exporter cannot write this model "
                            f"({_first_line(err)}){hint}") from err


@contextlib.contextmanager
def _stdout_to_log(what: str) -> Iterator[None]:
    """What is written to file descriptor 1 inside (torch's C++ prints its whole IR graph
    there when an export fails) goes to the debug log instead: stdout is the command's."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no file descriptor 1
        yield
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        try:
            yield
        finally:
            with contextlib.suppress(OSError, ValueError):
                sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace").strip()
            if text:
                log.debug("%s printed:\n%s", what, text)


def _export_torchscript(wrapper: nn.Module, tensors: tuple[torch.Tensor, ...], out: Path
                        ) -> None:
    try:
        with torch.enable_grad():  # as for ONNX: the plain attention, not the fused path
            traced = torch.jit.trace(  # type: ignore[no-untyped-call]
                wrapper, tensors, check_trace=False)
        traced.save(str(out))
    except OSError:  # the disk, not the model
        raise
    except Exception as err:  # torch's tracer and writer raise RuntimeError for either
        raise TrainingError(f"TorchScript cannot write this model ({_first_line(err)})"
                            ) from err


def _first_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    text = lines[0] if lines else ""
    text = text if len(text) <= 200 else text[:197] + "..."
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _verify(wrapper: nn.Module, path: Path, fmt: str, inputs: list[str], horizon: int,
            *, name: Path) -> float | None:
    """Max abs difference of the written model's probabilities from torch's, on a random
    batch of another size than the export's (so the batch axis is checked dynamic);
    ``path`` is the file written, ``name`` what messages call it."""
    batch = example_batch(inputs, batch=3, seed=1)
    with torch.inference_mode():
        want = wrapper(*(torch.from_numpy(batch[k]) for k in inputs)).numpy()
    if fmt == "onnx":
        try:
            from paad_data.deploy.runtime import OnnxModel, Sidecar, import_onnxruntime

            import_onnxruntime()
        except MissingExtraError:
            log.warning("%s: onnxruntime is not installed; the export was not verified", name)
            return None
        spec = Sidecar(path, {"horizon": horizon, "inputs": [
            {"name": k, "dtype": INPUT_SPECS[k][1]} for k in inputs]})
        got = OnnxModel(path, threads=1, sidecar=spec).run(batch)
    else:
        loaded = torch.jit.load(str(path))  # type: ignore[no-untyped-call]
        with torch.inference_mode():
            got = loaded(*(torch.from_numpy(batch[k]) for k in inputs)).numpy()
    return float(np.max(np.abs(np.asarray(got, np.float64) - want)))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_sidecar(model_file: Path, *, fmt: str, opset: int | None, inputs: list[str],
                  checkpoint: Path, train_config: Any, horizon: int,
                  max_abs_diff: float | None) -> Path:
    """The sidecar: the graph's inputs (name, shape, dtype), its output, the extraction
    config of the model's dataset (None when it holds none), the horizon, the version."""
    from paad_data.replay.run import dataset_config

    dataset = Path(train_config.dataset)
    config = dataset_config(dataset) if dataset.is_dir() else None
    if config is None:
        log.warning("%s: the training dataset %s holds no stored config; the sidecar has "
                    "none (replay and the node then use the extraction defaults or --config)",
                    checkpoint, dataset)
    data = {
        "format": SIDECAR_FORMAT,
        "paad_data_version": paad_data.__version__,
        "model_file": model_file.name,
        "model_format": fmt,
        "model_sha256": _sha256(model_file),
        "opset": opset,
        "inputs": [{"name": key, "shape": [BATCH, *INPUT_SPECS[key][0]],
                    "dtype": INPUT_SPECS[key][1]} for key in inputs],
        "outputs": [{"name": OUTPUT, "shape": [BATCH, horizon], "dtype": "float32"}],
        "horizon": horizon,
        "normalisation": {"image_mean": list(IMAGENET_MEAN), "image_std": list(IMAGENET_STD),
                          "lidar_max_m": LIDAR_MAX_M, "path_image_scale": 1.0 / 255.0,
                          "in_graph": True},
        "model": train_config.model.to_dict(),
        "checkpoint": str(checkpoint),
        "dataset": str(dataset),
        "extraction_config": None if config is None else config.to_dict(),
        "verified_max_abs_diff": max_abs_diff,
    }
    text = json.dumps(data, indent=1) + "\n"
    return write_output(sidecar_of(model_file),
                        lambda tmp: tmp.write_text(text, encoding="utf-8"))
