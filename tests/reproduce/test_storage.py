"""``--storage``: run directories copied to a folder or to S3 (a moto server on 127.0.0.1) in the
order a resume needs, read back whole, and refused before any work when they cannot be used."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from poil.reproduce.storage import StorageError, StorageSpec

S3_PORT = 5066


@pytest.fixture(scope="module")
def s3():
    """A moto S3 server on 127.0.0.1 with one bucket, ``poil-runs``; the AWS_* environment
    pointing at it for the module's tests."""
    pytest.importorskip("s3fs")
    boto3 = pytest.importorskip("boto3")
    from moto.server import ThreadedMotoServer

    env = {
        "AWS_ACCESS_KEY_ID": "testing",
        "AWS_SECRET_ACCESS_KEY": "testing",
        "AWS_DEFAULT_REGION": "us-east-1",
        "AWS_ENDPOINT_URL": f"http://127.0.0.1:{S3_PORT}",
    }
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=S3_PORT, verbose=False)
    server.start()
    boto3.client("s3").create_bucket(Bucket="poil-runs")
    yield "s3://poil-runs/reproduce"
    server.stop()
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _run_dir(path: Path, step: int) -> Path:
    """A run directory as a run leaves it between two checkpoints."""
    path.mkdir(parents=True, exist_ok=True)
    (path / "config.json").write_text('{"config": {}}')
    (path / "checkpoint.npz").write_bytes(b"state at %d" % step)
    (path / "timing.jsonl").write_text("".join(f'{{"step": {s}}}\n' for s in range(1, step + 1)))
    (path / ".lock").write_text("")
    return path


@pytest.mark.parametrize("kind", ["folder", "s3"])
def test_a_run_directory_goes_to_storage_and_comes_back_whole(tmp_path, kind, request):
    uri = str(tmp_path / "storage") if kind == "folder" else request.getfixturevalue("s3")
    storage = StorageSpec(uri).open()
    storage.probe()
    local = _run_dir(tmp_path / "node" / "g1", step=2)
    push = storage.pusher(local, "smoke", "g1")
    push()
    assert not storage.finished("smoke", "g1")
    _run_dir(local, step=3)  # the next checkpoint: only changed files go again
    (local / "summary.json").write_text("{}")
    push()
    assert storage.finished("smoke", "g1")
    back = tmp_path / "elsewhere" / "g1"
    back.mkdir(parents=True)
    (back / "stale.txt").write_text("a node's older copy")
    assert storage.pull("smoke", "g1", back)
    assert sorted(p.name for p in back.iterdir()) == [
        "checkpoint.npz",
        "config.json",
        "summary.json",
        "timing.jsonl",
    ]
    assert (back / "checkpoint.npz").read_bytes() == b"state at 3"
    assert not storage.pull("smoke", "never-started", tmp_path / "x")
    # What poil status reads, with the storage's times.
    view = tmp_path / "view"
    storage.status_view("smoke", ["g1"], view)
    assert sorted(p.name for p in (view / "smoke" / "g1").iterdir()) == [
        "summary.json",
        "timing.jsonl",
    ]
    assert json.loads((view / "smoke" / "g1" / "timing.jsonl").read_text().splitlines()[-1]) == {
        "step": 3
    }


def test_files_go_in_the_order_a_resume_needs(tmp_path, monkeypatch):
    """config.json first, summary.json last, the rest as the run wrote them: a copy cut off
    mid-way never has a summary without the checkpoint before it."""
    storage = StorageSpec(str(tmp_path / "storage")).open()
    local = tmp_path / "run"
    local.mkdir()
    for i, name in enumerate(["summary.json", "eval.csv", "checkpoint.npz", "config.json"]):
        (local / name).write_text(name)
        os.utime(local / name, ns=(10**18 + i, 10**18 + i))
    os.utime(local / "checkpoint.npz", ns=(1, 1))  # written before eval.csv
    sent = []
    monkeypatch.setattr(storage.fs, "put_file", lambda src, dst: sent.append(Path(src).name))
    monkeypatch.setattr(storage.fs, "mv", lambda src, dst: None)
    storage.pusher(local, "smoke", "g")()
    assert sent == ["config.json", "checkpoint.npz", "eval.csv", "summary.json"]


def test_a_bucket_that_does_not_exist_is_refused_by_the_probe(s3):
    with pytest.raises(StorageError, match="s3://missing-bucket/x: cannot write there .*bucket"):
        StorageSpec("s3://missing-bucket/x").open().probe()
    StorageSpec(s3).open().probe()  # the bucket that exists takes the probe


def test_storage_options_are_a_json_object():
    from poil.reproduce.storage import parse_options

    assert parse_options('{"endpoint_url": "http://127.0.0.1:9000"}') == {
        "endpoint_url": "http://127.0.0.1:9000"
    }
    for bad in ("[1]", "{nope"):
        with pytest.raises(StorageError, match="--storage-options: expected a JSON object"):
            parse_options(bad)


@pytest.mark.parametrize("kind", ["folder", "s3"])
def test_status_reads_storage_only_after_a_read_probe(tmp_path, kind, request, capsys):
    """`poil status --storage`: a missing bucket, a mistyped prefix or an empty folder is one
    line and exit 2, not "0 of N done"; storage that holds runs is read."""
    from poil.cli import main

    if kind == "folder":
        good, missing = str(tmp_path / "store"), str(tmp_path / "typo")
        (tmp_path / "store").mkdir()
    else:
        good = request.getfixturevalue("s3") + "-status"  # a prefix no other test fills
        missing = "s3://no-such-bucket/reproduce"
    status = ["status", "table1", "--work", str(tmp_path / "w"), "--results", str(tmp_path)]
    for uri in (missing, good):  # the good one is empty yet
        with pytest.raises(SystemExit) as out:
            main([*status, "--storage", uri])
        assert out.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no such bucket or folder, or nothing in it yet" in err[0]
    spec = StorageSpec(good).open()
    spec.pusher(_run_dir(tmp_path / "run", 3), "smoke", "g")()
    main([*status, "--storage", good])
    assert "table1 at scale smoke" in capsys.readouterr().out


def test_status_names_an_endpoint_that_does_not_answer(tmp_path, capsys, monkeypatch):
    pytest.importorskip("s3fs")
    from poil.cli import main

    monkeypatch.setenv("AWS_ACCESS_KEY_ID", "x")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "x")
    options = json.dumps(
        {
            "endpoint_url": "http://127.0.0.1:9",
            "config_kwargs": {"retries": {"max_attempts": 1}, "connect_timeout": 1},
        }
    )
    with pytest.raises(SystemExit) as out:
        main(
            [
                "status",
                "table1",
                "--results",
                str(tmp_path),
                "--storage",
                "s3://b/p",
                "--storage-options",
                options,
            ]
        )
    assert out.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "s3://b/p: cannot read there" in err[0]
