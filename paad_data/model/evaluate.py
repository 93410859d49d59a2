"""Scoring a split with a trained model, and the evaluation report: F1 at 0.5 and PR-AUC
over every (datapoint, step), per day and overall, with the PR curve and score densities."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from paad_data import names
from paad_data.errors import TrainingError
from paad_data.model.augment import prepare
from paad_data.model.checkpoint import NO_DATASET, load_checkpoint
from paad_data.model.chunks import fields_for
from paad_data.model.loader import make_loader
from paad_data.model.metrics import average_precision, f1_at, precision_recall_curve
from paad_data.model.network import PAAD
from paad_data.model.stream import KEY_INDEX, ChunkStream
from paad_data.store.splits import SplitRows, read_split
from paad_data.viz.figures import pr_curve, score_densities
from paad_data.viz.plot import with_format

log = logging.getLogger(__name__)
PREDICTIONS_FILE = "predictions.parquet"
REPORT_FILE = "metrics.json"
PR_CURVE_FILE = "pr_curve.png"
DENSITY_FILE = "score_density.png"
OVERALL = "overall"


def predict_rows(
    model: PAAD, stream: ChunkStream, device: torch.device, *, workers: int = 0,
) -> npt.NDArray[np.float32]:
    """Failure probabilities (M, T) for every row of the stream's split, in split order,
    computed in float32 on every device (bf16 would round the scores to about 2,400
    distinct values and move the average precision)."""
    out = np.full((len(stream.rows), model.config.horizon), np.nan, dtype=np.float32)
    model.eval()
    loader = make_loader(stream, workers=workers, pin_memory=device.type == "cuda")
    with torch.inference_mode():
        for batch in loader:
            logits = model(prepare(batch, device)).logits
            out[batch[KEY_INDEX].numpy()] = torch.sigmoid(logits.float()).cpu().numpy()
    if np.isnan(out).any():
        raise TrainingError(f"{stream.rows.path}: {int(np.isnan(out).any(1).sum())} rows got "
                            "no prediction; the loader lost them")
    return out


@dataclass(frozen=True)
class Scores:
    """One row of the report: a day or ``overall``."""

    name: str
    datapoints: int
    anomalous: int
    positive_steps: int
    f1: float
    pr_auc: float


def score_table(rows: SplitRows, probs: npt.NDArray[np.floating]) -> list[Scores]:
    """Scores per day, then overall, over every (datapoint, step)."""
    groups = [(str(d), rows.day == d) for d in np.unique(rows.day)]
    groups.append((OVERALL, np.ones(len(rows), dtype=bool)))
    table = []
    for name, mask in groups:
        y, p = rows.label[mask], probs[mask]
        table.append(Scores(name, int(mask.sum()), int(y.any(axis=1).sum()), int(y.sum()),
                            f1_at(y, p), average_precision(y, p)))
    return table


@dataclass(frozen=True)
class EvalResult:
    scores: list[Scores]
    out_dir: Path
    predictions: Path
    report: Path
    pr_curve: Path
    density: Path

    @property
    def overall(self) -> Scores:
        return self.scores[-1]

    def to_dict(self) -> dict[str, Any]:
        return {
            "overall": asdict(self.overall),
            "days": [asdict(s) for s in self.scores[:-1]],
            "files": {k: str(getattr(self, k)) for k in
                      ("predictions", "report", "pr_curve", "density")},
        }


def write_predictions(path: Path, rows: SplitRows, probs: npt.NDArray[np.floating]) -> Path:
    """The split's rows with their labels and scores, one column per step."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns: dict[str, Any] = {
        names.COL_SHARD: pa.array([rows.shards[i] for i in rows.shard_id]),
        names.COL_ROW: pa.array(rows.row), names.COL_DAY: pa.array(rows.day.tolist()),
        names.COL_FLIP: pa.array(rows.flip),
    }
    for t in range(probs.shape[1]):
        columns[f"label_{t}"] = pa.array(rows.label[:, t])
    for t in range(probs.shape[1]):
        columns[f"score_{t}"] = pa.array(probs[:, t].astype(np.float32))
    tmp = path.with_name(f"{names.TMP_PREFIX}{path.name}")
    pq.write_table(pa.table(columns), tmp)
    tmp.replace(path)
    return path


def read_predictions(path: Path) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
    """``(labels, scores)`` (M, T) back from a predictions file."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    steps = sum(1 for c in table.column_names if c.startswith("score_"))
    labels = np.stack([table.column(f"label_{t}").to_numpy() for t in range(steps)], axis=1)
    scores = np.stack([table.column(f"score_{t}").to_numpy() for t in range(steps)], axis=1)
    return labels.astype(np.uint8), scores.astype(np.float32)


def _dataset_of_split(split_file: Path, checkpoint: Path) -> Path:
    """The dataset folder a split file lies in (DATASET/splits/NAME/FILE)."""
    folder = split_file.resolve().parent.parent.parent
    if split_file.resolve().parent.parent.name == names.SPLITS_DIR and \
            (folder / names.DATASET_META_FILE).is_file():
        return folder
    raise TrainingError(f"{checkpoint} records no dataset and {split_file} is not in a "
                        "dataset's splits folder: give the dataset folder")


def json_safe(data: Any) -> Any:
    """NaN (a day without failures has no PR-AUC) becomes null, so the JSON is valid."""
    if isinstance(data, dict):
        return {k: json_safe(v) for k, v in data.items()}
    if isinstance(data, list):
        return [json_safe(v) for v in data]
    if isinstance(data, float) and not np.isfinite(data):
        return None
    return data


def evaluate(
    checkpoint: Path, split_file: Path, *, dataset: Path | None = None,
    out_dir: Path | None = None, device: str = "auto", workers: int = 0,
    figure_format: str = "png",
    arch: str | None = None,
    shown: Callable[[object], str] = str,
) -> EvalResult:
    """Score ``split_file`` with the checkpoint's model and write the report and pictures
    (default folder: ``RUN_DIR/eval-<split name>/``).

    ``checkpoint`` may be the authors' trained PAAD file; its dataset is then ``dataset``,
    or the one the split file lies in (``DATASET/splits/NAME/FILE``). ``arch``, if given,
    must be the checkpoint's architecture. ``shown`` names the checkpoint, split and
    dataset in the report and the log (the URLs local copies stand for)."""
    dev = torch.device("cuda" if device in ("auto", "cuda") and torch.cuda.is_available()
                       else "cpu")
    model, config = load_checkpoint(checkpoint, dev, arch=arch)
    data_dir = dataset if dataset is not None else config.dataset
    if data_dir == NO_DATASET:
        data_dir = _dataset_of_split(split_file, checkpoint)
    rows = read_split(data_dir, split_file)
    stream = ChunkStream(data_dir, rows, fields_for(config.model.modalities,
                                                    config.model.path_view),
                         batch_size=64, shuffle=False)
    probs = predict_rows(model, stream, dev, workers=workers)  # float32
    out = out_dir if out_dir is not None else checkpoint.parent / f"eval-{split_file.stem}"
    out.mkdir(parents=True, exist_ok=True)
    table = score_table(rows, probs)
    predictions = write_predictions(out / PREDICTIONS_FILE, rows, probs)
    precision, recall, _ = precision_recall_curve(rows.label, probs)
    positive = rows.label.reshape(-1).astype(bool)
    flat = probs.reshape(-1)
    curve = pr_curve({f"{split_file.stem} (AP {table[-1].pr_auc:.3f})": (precision, recall)},
                     with_format(out / PR_CURVE_FILE, figure_format),
                     prevalence=float(positive.mean()) if positive.size else None)
    density = score_densities(flat[~positive], flat[positive],
                              with_format(out / DENSITY_FILE, figure_format))
    result = EvalResult(table, out, predictions, out / REPORT_FILE, curve, density)
    report = {"checkpoint": shown(checkpoint), "split": shown(split_file),
              "dataset": shown(data_dir), **result.to_dict()}
    report["files"] = {k: shown(getattr(result, k)) for k in report["files"]}
    result.report.write_text(json.dumps(json_safe(report), indent=2), encoding="utf-8")
    log.info("evaluated %s on %s: F1 %.4f, PR-AUC %.4f", shown(checkpoint), shown(split_file),
             result.overall.f1, result.overall.pr_auc)
    return result
