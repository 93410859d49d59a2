"""preview, card, export-paad and import-paad on a dataset URL (memory://: in this
process, no server), and a dataset URL as paad.toml's [dataset] dir."""

from __future__ import annotations

import uuid

import fsspec

from paad_data import names


def test_preview_card_export_and_import_take_a_dataset_url(
    cli, recordings, tmp_path, monkeypatch
) -> None:
    url = f"memory://paad-{uuid.uuid4().hex[:8]}/ds"
    fs = fsspec.filesystem("memory")
    assert cli("extract", str(recordings[0]), str(recordings[3]), "-o", url,
               "--workers", "1").code == 0
    got = cli("preview", url, "-o", tmp_path / "p.png", "--n", "2")
    assert got.code == 0, got.err
    assert (tmp_path / "p.png").stat().st_size > 0
    got = cli("card", url, "--n", "0", "--no-reread")
    assert got.code == 0, got.err
    assert fs.exists(f"{url}/README.md")
    out = f"{url}-export"
    got = cli("export-paad", url, "-o", out)
    assert got.code == 0, got.err
    csv = next(k for k in fs.find(out) if k.endswith(".csv"))
    images = next(k for k in fs.ls(out, detail=False) if "images" in k)
    got = cli("import-paad", f"memory://{csv}", f"memory://{images}", "-o", f"{url}-imported")
    assert got.code == 0, got.err
    assert fs.exists(f"{url}-imported/{names.INDEX_FILE}")

    (tmp_path / "paad.toml").write_text(f'[dataset]\ndir = "{url}"\n')
    monkeypatch.chdir(tmp_path)
    got = cli("validate")
    assert got.code == 0, got.err


def test_the_python_api_on_a_dataset_url(recordings, tmp_path) -> None:
    """open_dataset, split and train_config take a URL as the CLI does; the arrays are
    those of the same dataset extracted locally."""
    import numpy as np
    import pytest

    import paad_data
    from paad_data.errors import UsageError

    url = f"memory://paad-{uuid.uuid4().hex[:8]}/ds"
    local = tmp_path / "ds"
    two = [recordings[0], recordings[3]]
    paad_data.extract(two, url, workers=1)
    paad_data.extract(two, local, workers=1)
    result = paad_data.split(url, test_count=1)
    assert result.summaries
    assert fsspec.filesystem("memory").exists(f"{url}/splits/default/train.parquet")
    remote = paad_data.open_dataset(url, cache=tmp_path / "cache")
    here = paad_data.open_dataset(local)
    assert len(remote) == len(here) > 0 and remote.days == here.days
    for i in (0, len(here) - 1):
        np.testing.assert_array_equal(remote[i]["image"], here[i]["image"])
        np.testing.assert_array_equal(remote[i]["lidar"], here[i]["lidar"])
    assert remote.splits == ["default"] and len(remote.split().train) > 0
    with pytest.raises(UsageError, match="needs cache=DIR"):
        paad_data.train_config(url, arch="tiny", device="cpu")
    config = paad_data.train_config(url, arch="tiny", device="cpu", cache=tmp_path / "cache")
    assert config.dataset.is_relative_to((tmp_path / "cache").resolve())
    assert (config.split / "train.parquet").is_file()
