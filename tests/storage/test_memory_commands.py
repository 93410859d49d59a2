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
