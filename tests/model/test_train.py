"""Training learns the tiny dataset, shuffled labels do not, seeds repeat, runs resume, and
evaluation's numbers are the metric functions applied to its saved predictions."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

from paad_data.errors import TrainingError
from paad_data.model.checkpoint import load_checkpoint, predict
from paad_data.model.evaluate import evaluate, read_predictions
from paad_data.model.metrics import average_precision, f1_at
from paad_data.model.network import ModelConfig
from paad_data.model.train import resume_config, train
from paad_data.model.train_config import TrainConfig
from paad_data.store.splits import read_split


def _config(ds, **kw) -> TrainConfig:
    """The tiny CPU variant with its recipe (scratch: nothing frozen, alpha 10 on the summed
    step BCE), one epoch unless told."""
    base = TrainConfig.from_recipe("scratch", dataset=ds.root, split=ds.splits,
                                   model=ModelConfig(arch="tiny"), epochs=1, device="cpu",
                                   workers=1, seed=0)
    return dataclasses.replace(base, **kw)


@pytest.fixture(scope="module")
def learned(tiny_dataset, tmp_path_factory):
    return train(_config(tiny_dataset, epochs=3), tmp_path_factory.mktemp("learned") / "run")


def test_the_model_learns_and_shuffled_labels_do_not(tiny_dataset, shuffled_tiny_dataset,
                                                     learned, tmp_path) -> None:
    rows = read_split(tiny_dataset.root, tiny_dataset.splits / "test.parquet")
    base_rate = float(rows.label.mean())
    # The control: the same samples, their training labels shuffled before the split.
    shuffled = shuffled_tiny_dataset
    assert np.array_equal(read_split(shuffled.root, shuffled.splits / "test.parquet").label,
                          rows.label)
    control = train(_config(shuffled, epochs=3), tmp_path / "control")
    assert learned.best_pr_auc >= 0.85
    assert control.best_pr_auc < 0.5
    assert control.best_pr_auc < base_rate + 0.25
    assert learned.history[-1].bce < learned.history[0].bce


def test_run_folder_holds_what_the_issue_lists(learned) -> None:
    run = learned.run_dir
    for name in ("metrics.csv", "best.pt", "last.pt", "config.json", "learning_curve.png"):
        assert (run / name).is_file(), name
    with (run / "metrics.csv").open() as f:
        lines = list(csv.DictReader(f))
    assert [int(r["epoch"]) for r in lines] == [1, 2, 3]
    best = max(lines, key=lambda r: float(r["pr_auc"]))
    assert float(best["pr_auc"]) == pytest.approx(learned.best_pr_auc)
    config = json.loads((run / "config.json").read_text())
    assert config["model"]["arch"] == "tiny" and config["recipe"] == "scratch"
    assert config["alpha"] == 10.0 and config["bce_reduction"] == "sum"


def test_a_finished_run_is_not_resumed_to_no_epoch(tiny_dataset, tmp_path) -> None:
    config = _config(tiny_dataset, model=ModelConfig(modalities=("lidar",)), jitter=False)
    train(config, tmp_path / "run")
    for epochs in (None, 1):
        with pytest.raises(TrainingError, match=r"already trained|the run is complete") as err:
            resume_config(tmp_path / "run", epochs=epochs)
        assert "\n" not in str(err.value)
    assert resume_config(tmp_path / "run", epochs=2).epochs == 2


def test_an_eval_split_without_failures_gives_an_undefined_best_not_a_placeholder(
        tiny_dataset, tmp_path) -> None:
    import shutil

    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from paad_data import names

    split = tmp_path / "split"
    shutil.copytree(tiny_dataset.splits, split)
    test = pq.read_table(split / "test.parquet")
    pq.write_table(test.filter(pc.invert(test[names.COL_ANOMALOUS])), split / "test.parquet")
    config = _config(tiny_dataset, split=split, epochs=2,
                     model=ModelConfig(modalities=("lidar",)), jitter=False)
    result = train(config, tmp_path / "run")
    assert all(np.isnan(r.pr_auc) for r in result.history)
    assert np.isnan(result.best_pr_auc) and result.best_epoch == 1


def test_a_frozen_trunk_without_starting_weights_is_warned_about(tiny_dataset, tmp_path,
                                                                 caplog) -> None:
    import logging

    frozen = _config(tiny_dataset, model=ModelConfig(arch="tiny", freeze_backbone=True))
    with caplog.at_level(logging.WARNING, logger="paad_data.model.train"):
        train(frozen, tmp_path / "frozen")
        (text,) = [r.getMessage() for r in caplog.records if "random weights" in r.getMessage()]
        assert "--init-from" in text and "--unfreeze" in text
        caplog.clear()
        train(_config(tiny_dataset), tmp_path / "trained")  # nothing frozen: no warning
        assert not [r for r in caplog.records if "random weights" in r.getMessage()]


def test_fixed_seeds_give_the_same_metrics_twice(tiny_dataset, tmp_path) -> None:
    config = _config(tiny_dataset)
    a = train(config, tmp_path / "a").history[-1]
    b = train(config, tmp_path / "b").history[-1]
    assert (a.loss, a.pr_auc, a.f1) == (b.loss, b.pr_auc, b.f1)
    assert a.loss > 0 and np.isfinite(a.pr_auc)


def test_resume_continues_where_it_stopped(tiny_dataset, tmp_path) -> None:
    config = _config(tiny_dataset, model=ModelConfig(modalities=("lidar",)), jitter=False)
    whole = train(dataclasses.replace(config, epochs=2), tmp_path / "whole")
    train(config, tmp_path / "part")
    resumed = train(resume_config(tmp_path / "part", epochs=2), tmp_path / "part", resume=True)
    assert [r.epoch for r in resumed.history] == [1, 2]
    assert resumed.history[-1].loss == pytest.approx(whole.history[-1].loss, rel=1e-5)
    assert resumed.history[-1].pr_auc == pytest.approx(whole.history[-1].pr_auc, abs=1e-6)


def test_evaluate_reports_the_metrics_of_its_saved_predictions(tiny_dataset, learned,
                                                               tmp_path) -> None:
    split = tiny_dataset.splits / "test.parquet"
    result = evaluate(learned.best, split, out_dir=tmp_path / "eval", device="cpu")
    labels, scores = read_predictions(result.predictions)
    assert result.overall.pr_auc == average_precision(labels, scores)
    assert result.overall.f1 == f1_at(labels, scores)
    assert result.overall.pr_auc == pytest.approx(learned.best_pr_auc, abs=1e-6)
    assert {s.name for s in result.scores[:-1]} == {"2020-09-04"}
    for path in (result.pr_curve, result.density, result.report):
        assert path.stat().st_size > 1000
    # load_checkpoint + predict (the replay API) give the same scores.
    model, config = load_checkpoint(learned.best)
    assert config.dataset == tiny_dataset.root
    rows = read_split(tiny_dataset.root, split)
    import zarr

    group = zarr.open_group(str(tiny_dataset.root / "shards" / f"{rows.shards[0]}.zarr"),
                            mode="r")
    first = np.flatnonzero(rows.shard_id == 0)[:4]
    batch = {k: np.asarray(group[k][:])[rows.row[first]] for k in ("image", "path_image",
                                                                  "lidar")}
    assert np.allclose(predict(model, batch), scores[first], atol=1e-5)


def test_missing_run_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(TrainingError, match="no such checkpoint"):
        resume_config(tmp_path / "nothing")
