"""What a command prints, writes and records for URLs: no signed URL's query or
credential in any output, every written file uploaded (or the URL refused), the URLs the
user gave named instead of their scratch copies, a run trained from a URL evaluated
without naming its dataset, and bad storage settings named (issue 17's review)."""

from __future__ import annotations

import contextlib
import http.server
import json
import logging
import os
import shutil
import threading
from pathlib import Path

import pytest
from s3_helpers import upload

from paad_data import names

SCRATCH = "paad-remote-"


def clean(got) -> str:
    """Everything the command printed, checked for what it must never name."""
    text = got.out + got.err
    assert SCRATCH not in text, text
    assert "Traceback" not in text, text
    assert "testing-secret-value" not in text and "testing-key-id" not in text, text
    return text


@pytest.fixture
def mcap_file(tmp_path_factory) -> Path:
    from paad_data.synth import synthesize

    return synthesize(tmp_path_factory.mktemp("mcap17"), days=1, recordings_per_day=1,
                      minutes=0.2, fmt="mcap", seed=2)[0]


@contextlib.contextmanager
def plain_http_server(folder: Path):
    """``python -m http.server`` on 127.0.0.1: no range requests, the query ignored."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, directory=str(folder), **kwargs)

        def log_message(self, *args: object) -> None:
            pass

    class Server(http.server.ThreadingHTTPServer):
        def handle_error(self, request: object, client_address: object) -> None:
            pass  # a client that stops reading part-way (a ranged read of a whole file)

    server = Server(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def test_a_signed_urls_query_is_never_printed(cli, s3, s3fs_of, mcap_file, tmp_path) -> None:
    upload(s3fs_of, [mcap_file], f"{s3}/pub")
    url = s3fs_of.url(f"{s3.removeprefix('s3://')}/pub/{mcap_file.name}", expires=600)
    assert "Signature=" in url
    got = cli("-v", "extract", url, "-o", str(tmp_path / "pds"), "--workers", "1")
    assert got.code == 0, got.err
    text = clean(got)
    assert "Signature" not in text and "AWSAccessKeyId" not in text, text
    assert f"{url.split('?', 1)[0]}: extracted:" in got.out
    shard = next((tmp_path / "pds" / names.SHARDS_DIR).glob("*.zarr/zarr.json"))
    assert "Signature" not in shard.read_text()


def test_a_server_without_range_reads_gets_the_recording_staged(cli, mcap_file) -> None:
    with plain_http_server(mcap_file.parent) as base:
        url = f"{base}/{mcap_file.name}?X-Amz-Signature=SECRET123"
        got = cli("inspect", url, "--json")
        text = clean(got)
        assert got.code == 0, got.err
        assert "SECRET123" not in text and "X-Amz" not in text
        report = json.loads(got.out)[0]
        assert report["path"] == url.split("?", 1)[0] and report["messages"] > 0
        missing = cli("inspect", f"{base}/none.mcap?X-Amz-Signature=SECRET123")
        assert missing.code != 0 and "SECRET123" not in clean(missing)
        assert f"{base}/none.mcap" in missing.error_line()


def test_storage_libraries_never_log_below_info_and_dask_only_with_verbose(cli) -> None:
    from paad_data.cli.main import CLUSTER_LOGGERS, STORAGE_LOGGERS, quiet_libraries

    try:
        cli("validate", "/nonexistent/ds")
        assert all(logging.getLogger(n).level == logging.WARNING
                   for n in STORAGE_LOGGERS + CLUSTER_LOGGERS)
        assert {"distributed", "botocore", "urllib3"} <= set(STORAGE_LOGGERS + CLUSTER_LOGGERS)
        cli("-v", "validate", "/nonexistent/ds")
        assert all(logging.getLogger(n).getEffectiveLevel() == logging.INFO
                   for n in STORAGE_LOGGERS + CLUSTER_LOGGERS)
    finally:
        quiet_libraries(False)
    from paad_data.cli.main import _LibraryLevels

    def record(name: str, level: int) -> logging.LogRecord:
        return logging.LogRecord(name, level, __file__, 1, "x", None, None)

    quiet, verbose = _LibraryLevels(False), _LibraryLevels(True)
    # distributed sets its loggers' levels again on import: the handlers' filter holds.
    assert not quiet.filter(record("distributed.scheduler", logging.INFO))
    assert verbose.filter(record("distributed.scheduler", logging.INFO))
    assert not verbose.filter(record("botocore.endpoint", logging.DEBUG))
    assert quiet.filter(record("paad_data.extraction", logging.INFO))


def test_outputs_to_urls_are_uploaded_or_refused(cli, s3, s3fs_of, local_dataset, tmp_path,
                                                 monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    root = s3.removeprefix("s3://")
    got = cli("preview", str(local_dataset), "-o", f"{s3}/prev.png", "--n", "2")
    assert got.code == 0, got.err
    assert f"wrote {s3}/prev.png:" in clean(got)
    assert s3fs_of.cat_file(f"{root}/prev.png")[:4] == b"\x89PNG"
    assert not Path("s3:").exists()
    for args in (("export-model", "run/best.pt", "-o", f"{s3}/paad.onnx"),
                 ("export-checkpoint", "run/best.pt", "-o", f"{s3}/paad.pth"),
                 ("train", "--dataset", str(local_dataset), "--cache", f"{s3}/cache"),
                 ("demo", f"{s3}/demo"), ("synth", f"{s3}/recordings", "--days", "1")):
        refused = cli(*args)
        assert refused.code == 2, (args, refused.err)
        assert "not a URL" in refused.error_line() and s3 in refused.error_line()
    assert not Path("s3:").exists()


def test_a_run_trained_from_a_url_names_and_finds_its_dataset(
    cli, s3, s3fs_of, recordings, tmp_path, monkeypatch, caplog
) -> None:
    monkeypatch.chdir(tmp_path)
    root = s3.removeprefix("s3://")
    ds, run = f"{s3}/ds", f"{s3}/runs/r1"
    recs = upload(s3fs_of, recordings[:4], f"{s3}/recs")
    assert cli("extract", recs, "-o", ds, "--workers", "1").code == 0

    (tmp_path / "paad.toml").write_text(f'[dataset]\ndir = "{ds}"\n')
    valid = cli("-v", "validate")  # botocore at DEBUG would print the access key id
    assert valid.code == 0 and f"{ds}: ok:" in clean(valid)
    assert json.loads(clean(cli("validate", ds, "--json")))["dataset"] == ds

    index = f"{root}/ds/{names.INDEX_FILE}"
    saved = s3fs_of.cat_file(index)
    s3fs_of.rm(index)
    for args in (("split", ds, "--by-day", "--test-count", "1"),
                 ("train", "--dataset", ds, "--arch", "tiny", "--epochs", "1")):
        no_index = cli(*args)
        assert no_index.code != 0 and ds in clean(no_index), no_index.err
    s3fs_of.pipe(index, saved)
    assert cli("split", ds, "--by-day", "--test-count", "1").code == 0

    trained = cli("train", "--dataset", ds, "--arch", "tiny", "--epochs", "1", "--device",
                  "cpu", "--workers", "0", "-o", run)
    assert trained.code == 0, trained.err
    assert f"{run}: best test PR-AUC" in clean(trained)
    config = json.loads(s3fs_of.cat_file(f"{root}/runs/r1/config.json"))
    assert config["dataset_url"] == ds
    resumed = cli("train", "--resume", run, "--epochs", "2")  # its scratch copy is gone
    assert resumed.code == 0, resumed.err
    assert f"resuming {run} at epoch 2" in clean(resumed)

    split = f"{ds}/{names.SPLITS_DIR}/{names.DEFAULT_SPLIT_NAME}/test.parquet"
    scored = cli("evaluate", f"{run}/best.pt", "--split", split, "--device", "cpu")
    assert scored.code == 0, scored.err
    assert f"wrote {run}/eval-test/" in clean(scored)
    report = json.loads(s3fs_of.cat_file(f"{root}/runs/r1/eval-test/metrics.json"))
    assert (report["checkpoint"], report["split"], report["dataset"]) == (
        f"{run}/best.pt", split, ds)  # the URLs, not the scratch copies they were read from
    assert report["files"]["report"] == f"{run}/eval-test/metrics.json"
    assert all(v.startswith(f"{run}/eval-test/") for v in report["files"].values())

    # A run whose recorded dataset is gone: the dataset holding the split file.
    local_ds = tmp_path / "ds"
    s3fs_of.get(f"{root}/ds", str(local_ds), recursive=True)
    best = tmp_path / "best.pt"
    s3fs_of.get_file(f"{root}/runs/r1/best.pt", str(best))
    import torch

    state = torch.load(best, map_location="cpu", weights_only=False)
    state["config"].update(dataset_url=None, dataset=str(tmp_path / "gone"))
    torch.save(state, best)
    split_file = local_ds / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME / "test.parquet"
    assert cli("evaluate", best, "--split", split_file, "--device", "cpu",
               "-o", tmp_path / "ev").code == 0
    shutil.rmtree(local_ds / names.SPLITS_DIR)
    stray = tmp_path / "test.parquet"
    s3fs_of.get_file(f"{root}/ds/{names.SPLITS_DIR}/{names.DEFAULT_SPLIT_NAME}/test.parquet",
                     str(stray))
    lost = cli("evaluate", best, "--split", stray, "--device", "cpu")
    assert lost.code != 0 and "give --dataset" in lost.error_line() and "gone" in lost.err

    carded = cli("card", ds, "--no-reread", "--n", "2")
    assert carded.code == 0, carded.err
    assert f"wrote {ds}/README.md" in clean(carded)
    exported = cli("export-paad", ds, "-o", f"{s3}/exp")
    assert exported.code == 0, exported.err
    assert f"wrote {s3}/exp/" in clean(exported)

    caplog.clear()
    replayed = cli("replay", f"{recs}/{recordings[0].name}", "--checkpoint", f"{run}/best.pt",
                   "-o", f"{s3}/replay", "--mcap", f"{s3}/annot.mcap")
    assert replayed.code == 0, replayed.err
    text = clean(replayed)
    assert f"wrote {s3}/annot.mcap" in text and f"{s3}/replay/scores.csv" in text
    assert s3fs_of.exists(f"{root}/annot.mcap") and not Path("s3:").exists()
    assert "no stored config" not in caplog.text  # the training dataset's config, pulled


def test_credentials_in_paad_toml_are_refused_at_any_depth(cli, tmp_path, monkeypatch) -> None:
    (tmp_path / "paad.toml").write_text(
        '[storage.s3]\nclient_kwargs = {aws_secret_access_key = "zzzz"}\n')
    monkeypatch.chdir(tmp_path)
    got = cli("validate", "s3://bucket/ds")
    line = got.error_line()
    assert got.code == 3 and "zzzz" not in got.err
    assert "paad.toml" in line and "s3.client_kwargs.aws_secret_access_key" in line


def test_bad_storage_settings_are_named(cli, s3, s3fs_of, recordings, tmp_path,
                                        monkeypatch) -> None:
    from paad_data.storage import fs as storage_fs

    monkeypatch.chdir(tmp_path)
    url = f"{upload(s3fs_of, recordings[:1], f'{s3}/recs')}/{recordings[0].name}"
    (tmp_path / "paad.toml").write_text('[storage.s3]\nendpiont_url = "http://x:1"\n')
    typo = cli("validate", f"{s3}/ds")
    assert typo.code == 3, typo.err
    assert "paad.toml" in typo.error_line() and "endpiont_url" in typo.error_line()
    assert "endpoint_url" in typo.error_line()  # the close match
    (tmp_path / "paad.toml").unlink()

    good = os.environ["AWS_ENDPOINT_URL"]
    monkeypatch.setenv("AWS_ENDPOINT_URL", "127.0.0.1:9")
    storage_fs._cached.cache_clear()
    bad = cli("validate", f"{s3}/ds")
    assert bad.code == 3 and "AWS_ENDPOINT_URL" in bad.error_line(), bad.err
    assert "127.0.0.1:9" in bad.error_line()
    monkeypatch.setenv("AWS_ENDPOINT_URL", good)
    storage_fs._cached.cache_clear()

    monkeypatch.setenv("PAAD_STAGE_MAX_BYTES", "abc")
    two = cli("extract", url, f"{s3}/recs/{recordings[0].name}", "-o", f"{s3}/ds")
    assert two.code == 2 and clean(two).count("PAAD_STAGE_MAX_BYTES") == 1, two.err
    assert "'abc'" in two.error_line()
    monkeypatch.setenv("PAAD_STAGE_MAX_BYTES", "1000")
    small = cli("extract", url, "-o", f"{s3}/ds", "--workers", "1")
    assert small.code != 0 and "0.0 GB" not in small.err
    assert "over the 1.0 kB allowed" in small.err and " MB to stage" in small.err, small.err


def test_a_broken_staged_recording_is_named_by_its_url(cli, s3, s3fs_of, tmp_path) -> None:
    root = s3.removeprefix("s3://")
    s3fs_of.pipe(f"{root}/recs/broken.bag", b"#ROSBAG V2.0\n" + b"\0" * 64)
    got = cli("extract", f"{s3}/recs/broken.bag", "-o", str(tmp_path / "ds"), "--workers", "1")
    text = clean(got)
    assert got.code != 0 and "paad-extract-" not in text, text
    assert f"paad-data: error: {s3}/recs/broken.bag: " in got.error_line()
