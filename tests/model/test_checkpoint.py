"""``load_checkpoint`` and the commands that read or write checkpoints, on files that are
not what they should be: one line naming the file and what is wrong, the checkpoint's
exit code (12) or the usage one (2) for an output path, no traceback, nothing left."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from paad_data.errors import TrainingError
from paad_data.model.checkpoint import init_weights, load_checkpoint, save_checkpoint
from paad_data.model.network import PAAD, ModelConfig
from paad_data.model.train_config import TrainConfig


@pytest.fixture
def tiny(tmp_path) -> Path:
    torch.manual_seed(0)
    config = TrainConfig(dataset=tmp_path / "gone", split=tmp_path / "gone",
                         model=ModelConfig(arch="tiny"))
    return save_checkpoint(tmp_path / "best.pt", PAAD(config.model), config, epoch=1,
                           metrics={})


def _edited(path: Path, out: Path, edit) -> Path:
    raw = torch.load(path, weights_only=False)
    edit(raw["model"])
    torch.save(raw, out)
    return out


def _reshape(state) -> None:
    state["path_cnn.conv.0.weight"] = torch.zeros(1)


def _delete(state) -> None:
    del state["path_cnn.conv.0.bias"]


@pytest.mark.parametrize(("edit", "text"), [
    (_reshape, r"1 of another shape \(first: path_cnn\.conv\.0\.weight \(1\) in the file, "
               r"\(8, 1, 3, 3\) in the model\)"),
    (_delete, r"1 missing \(first: path_cnn\.conv\.0\.bias\)"),
])
def test_weights_that_do_not_fit_their_config(cli, tiny, tmp_path, edit, text) -> None:
    bad = _edited(tiny, tmp_path / "bad.pt", edit)
    with pytest.raises(TrainingError, match=rf"bad\.pt: its weights do not fit its config: "
                       rf"{text}"):
        load_checkpoint(bad)
    with pytest.raises(TrainingError, match=rf"bad\.pt: a paad-data checkpoint of another "
                       rf"network \(tiny, camera,lidar\): {text}"):
        init_weights(PAAD(ModelConfig(arch="tiny")), bad)
    for command in (["export-model", str(bad), "-o", str(tmp_path / "m.onnx")],
                    ["export-checkpoint", str(bad), "-o", str(tmp_path / "m.pth")]):
        code, stdout, stderr = cli(*command)
        assert code == 12 and stdout == "", stderr
        assert len(stderr.strip().splitlines()) == 1 and "bad.pt: its weights" in stderr
        assert "internal error" not in stderr and "Traceback" not in stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.pt", "best.pt"]


def test_foreign_files_say_what_they_are(tmp_path, tiny) -> None:
    model = torch.load(tiny, weights_only=False)["model"]
    bare = tmp_path / "bare.pth"
    torch.save(model, bare)
    with pytest.raises(TrainingError, match=r"bare\.pth: a bare state dict of \d+ tensors in "
                       r"paad-data's naming .* without the config .* give RUN_DIR/best\.pt"):
        load_checkpoint(bare)
    foreign = tmp_path / "foreign.pth"
    torch.save({"x.weight": torch.zeros(2)}, foreign)
    with pytest.raises(TrainingError, match=r"foreign\.pth: a bare state dict of 1 tensors "
                       r"\(e\.g\. x\.weight\) in no layout read here.*nets/paad\.pth"):
        load_checkpoint(foreign)
    other = tmp_path / "v2.pt"
    torch.save({"format": 2, "model": model}, other)
    with pytest.raises(TrainingError, match=r"v2\.pt: checkpoint format 2; this paad-data "
                       r"reads format 1"):
        load_checkpoint(other)
    tensor = tmp_path / "tensor.pt"
    torch.save(torch.zeros(3), tensor)
    with pytest.raises(TrainingError, match=r"tensor\.pt: a saved Tensor, not a paad-data"):
        load_checkpoint(tensor)


@pytest.mark.parametrize("where", ["folder", "under a file", "unwritable"])
def test_export_checkpoint_to_an_unwritable_place(cli, tiny, tmp_path, where) -> None:
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    out = {"folder": tmp_path / "adir", "under a file": tmp_path / "afile" / "paad.pth",
           "unwritable": Path("/proc/paad.pth")}[where]
    code, stdout, stderr = cli("export-checkpoint", str(tiny), "-o", str(out))
    assert code == 2 and stdout == "", stderr
    assert stderr.strip().splitlines() == [stderr.strip()] and f"-o {out}: " in stderr
    assert "Traceback" not in stderr and "internal error" not in stderr
    assert not list(tmp_path.rglob(".tmp-*")) and not any((tmp_path / "adir").iterdir())
