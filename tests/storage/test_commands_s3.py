"""Every step on s3:// URLs gives what the same step gives on local paths: extract,
split, validate, train (one epoch, tiny), evaluate and replay, against the local S3 server."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from s3_helpers import upload

from paad_data import names
from paad_data.storage.session import Locations
from paad_data.store.validate import array_checksums


def checksum_lines(out: str) -> list[str]:
    return sorted(line for line in out.splitlines() if "  " in line and "/" in line)


def test_the_pipeline_on_s3_gives_the_local_results(
    cli, s3, s3fs_of, recordings, local_dataset, tmp_path
) -> None:
    local = tmp_path / "local"
    shutil.copytree(local_dataset, local)
    recs = upload(s3fs_of, recordings, f"{s3}/recordings")
    ds = f"{s3}/ds"

    got = cli("extract", recs, "-o", ds, "--workers", "1")
    assert got.code == 0, got.err
    with Locations() as where:
        pulled = where.dataset(ds)
        assert array_checksums(pulled) == array_checksums(local)
        assert pq.read_table(pulled / names.INDEX_FILE).equals(
            pq.read_table(local / names.INDEX_FILE))
        attrs = json.loads(next((pulled / names.SHARDS_DIR).glob("*.zarr/zarr.json"))
                           .read_text())["attributes"]
    assert attrs["recording"]["path"].startswith(f"{s3}/recordings/")

    again = cli("extract", recs, "-o", ds, "--workers", "1")
    assert again.code == 0 and again.out.count("unchanged") == len(recordings)

    for where_ in (ds, local):
        done = cli("split", where_, "--by-day", "--test-count", "1")
        assert done.code == 0
    split_local = local / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME
    split_remote = f"{ds}/{names.SPLITS_DIR}/{names.DEFAULT_SPLIT_NAME}"
    remote_split = cli("split", ds, "--by-day", "--test-count", "1")
    assert f"wrote {split_remote}" in remote_split.out  # the URL, not the scratch copy
    for name in ("train.parquet", "test.parquet"):
        remote_table = pq.read_table(s3fs_of.open(f"{split_remote}/{name}".removeprefix("s3://")))
        assert remote_table.equals(pq.read_table(split_local / name))

    remote_sums = cli("validate", ds, "--checksums")
    local_sums = cli("validate", local, "--checksums")
    assert remote_sums.code == 0 and local_sums.code == 0, remote_sums.err
    assert checksum_lines(remote_sums.out) == checksum_lines(local_sums.out)
    assert len(checksum_lines(remote_sums.out)) == len(recordings) * len(names.SHARD_ARRAYS)

    runs = {}
    for key, dataset, out in (("s3", ds, f"{s3}/runs/tiny"),
                              ("local", str(local), str(tmp_path / "runs" / "tiny"))):
        trained = cli("train", "--dataset", dataset, "--arch", "tiny", "--epochs", "1",
                      "--device", "cpu", "--workers", "0", "--seed", "3", "-o", out,
                      "--cache", str(tmp_path / "cache"))
        assert trained.code == 0, trained.err
        runs[key] = out
    run_s3 = tmp_path / "run_s3"
    s3fs_of.get(runs["s3"].removeprefix("s3://"), str(run_s3), recursive=True)
    run_local = Path(runs["local"])
    assert {p.name for p in run_s3.iterdir()} == {p.name for p in run_local.iterdir()}
    import torch

    weights = [torch.load(run / "best.pt", map_location="cpu", weights_only=False)["model"]
               for run in (run_s3, run_local)]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])

    reports = []
    for dataset, run, split_dir, out in (
        (ds, runs["s3"], split_remote, f"{s3}/eval"),
        (str(local), runs["local"], str(split_local), str(tmp_path / "eval")),
    ):
        got = cli("evaluate", f"{run}/best.pt", "--split", f"{split_dir}/test.parquet",
                  "--dataset", dataset, "--device", "cpu", "--json", "-o", out)
        assert got.code == 0, got.err
        report = json.loads(got.out)
        reports.append({k: v for k, v in report.items() if k != "files"})
    assert reports[0] == reports[1]
    written = {Path(k).name for k in s3fs_of.ls(f"{s3}/eval".removeprefix("s3://"))}
    assert written == {p.name for p in (tmp_path / "eval").iterdir()}

    scores = []
    for rec, run, out in ((f"{recs}/{recordings[0].name}", runs["s3"], f"{s3}/replay"),
                          (str(recordings[0]), runs["local"], str(tmp_path / "replay"))):
        got = cli("replay", rec, "--checkpoint", f"{run}/best.pt", "-o", out)
        assert got.code == 0, got.err
        scores.append(out)
    remote_csv = s3fs_of.cat_file(f"{scores[0]}/scores.csv".removeprefix("s3://"))
    assert remote_csv == (Path(scores[1]) / "scores.csv").read_bytes()


@pytest.mark.parametrize("scheme", ["memory"])
def test_extract_to_memory_url(cli, scheme, recordings, local_dataset) -> None:
    url = f"{scheme}://paad-test/ds-{id(recordings)}"
    got = cli("extract", *map(str, recordings[:2]), "-o", url, "--workers", "1")
    assert got.code == 0, got.err
    with Locations() as where:
        pulled = where.dataset(url)
        sums = array_checksums(pulled)
    local = array_checksums(local_dataset)
    assert sums == {k: v for k, v in local.items() if k in sums} and len(sums) == 2
