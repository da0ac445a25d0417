"""``poil reproduce --executor ray`` on real multi-node Ray clusters started here, on 127.0.0.1 in
a network namespace of their own, whose worker nodes share no disk with the driver
(tests/end_to_end/cluster_scenarios.py runs each scenario; these tests check what it saw)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from poil.reproduce.local_cluster import private_network_command, why_unavailable
from tests import ROOT

pytest.importorskip("ray")
needs_cluster = pytest.mark.skipif(
    (reason := why_unavailable()) is not None, reason=f"local Ray cluster: {reason}"
)
SCENARIOS = Path(__file__).with_name("cluster_scenarios.py")


def scenario(name: str, base: Path, timeout_s: float = 600) -> dict:
    argv = private_network_command([sys.executable, str(SCENARIOS), name, str(base)])
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s)
    assert done.returncode == 0, done.stderr[-4000:]
    return json.loads((base / "report.json").read_text())


def _key(row: dict) -> tuple:
    return row["method"], row["selection"], row["seed"], row["step"], row["metric"]


@needs_cluster
def test_a_cluster_whose_nodes_share_no_disk_gives_the_local_rows(tmp_path):
    r = scenario("no_shared_disk", tmp_path)
    assert r["local_rc"] == 0, r["local_err"]
    assert r["ray_rc"] == 0, r["ray_err"]
    assert r["worker_sees_driver_folders"] is False  # its own disk, as on a cloud cluster
    # Every group came back to the driver's --work, and one of them was trained by the node
    # that could not see the data, the experts or the work directory.
    assert len(r["nodes"]) == 3 and r["worker"] in r["nodes"].values()
    local = {_key(row): row["value"] for row in r["local_rows"]}
    remote = {_key(row): row["value"] for row in r["ray_rows"]}
    assert remote.keys() == local.keys() and len(local) == 18
    assert remote == local  # same seeds, same device count per task: the same numbers
    # Bad input a cluster answers: one line, exit 2, before any group starts.
    token_rc, token_err = r["bad"]["token"]
    assert token_rc == 2 and "refused this client's token" in token_err
    assert len(token_err.splitlines()) == 1
    cpus_rc, cpus_err = r["bad"]["cpus"]
    assert cpus_rc == 2 and cpus_err.splitlines() == [
        "poil: error: --task-cpus 2: no node of the Ray cluster at 127.0.0.1:6390 has that "
        "many CPUs (its nodes have 1, 1)"
    ]
    assert r["bad_left_work"] is False


def _reproduce(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    """``poil reproduce table1 --tasks hopper --executor ray`` with ``args``, writing under
    ``tmp_path`` only."""
    poil = str(Path(sys.executable).with_name("poil"))
    argv = [
        poil,
        "reproduce",
        "table1",
        "--tasks",
        "hopper",
        "--executor",
        "ray",
        "--work",
        str(tmp_path / "w"),
        "--results",
        str(tmp_path / "r"),
        *args,
    ]
    return subprocess.run(argv, capture_output=True, text=True, timeout=120)


def test_an_address_no_cluster_answers_is_refused_at_once(tmp_path):
    out = _reproduce(tmp_path, "--address", "127.0.0.1:1")
    assert out.returncode == 2
    assert out.stderr.splitlines() == ["poil: error: --address: no Ray cluster at 127.0.0.1:1"]
    assert not (tmp_path / "w").exists()


@pytest.mark.parametrize(
    ("storage", "said"),
    [
        ("foo://bucket/x", "--storage foo://bucket/x: unknown scheme 'foo'"),
        ("{file}/below", "--storage {file}/below: cannot write there"),
    ],
)
def test_storage_that_cannot_be_used_is_refused_before_any_work(tmp_path, storage, said):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    storage, said = (x.replace("{file}", str(blocker)) for x in (storage, said))
    out = _reproduce(tmp_path, "--address", "127.0.0.1:1", "--storage", storage)
    assert out.returncode == 2
    (line,) = out.stderr.splitlines()
    assert line.startswith(f"poil: error: {said}")
    assert not (tmp_path / "w").exists()


@needs_cluster
def test_s3_storage_resumes_a_group_whose_node_and_driver_died(tmp_path):
    r = scenario("s3_kill", tmp_path)
    assert r["local_rc"] == 0, r["local_err"]
    assert r["ray_rc"] == 0, r["ray_err"] + r["driver1"]
    killed, moved, driver_killed = r["killed_at"], r["moved"], r["driver_killed_at"]
    # The worker node died mid-group, after a checkpoint had reached storage...
    assert killed["node"] == r["worker"] and killed["step"] >= 500
    assert "summary.json" not in killed["names"]
    # ... Ray reran the group on the head, which went on from that checkpoint ...
    assert moved["node"] != r["worker"] and moved["step"] > killed["step"]
    # ... then the driver died too, before the group ended, and was started again.
    assert "summary.json" not in driver_killed["names"]
    steps = r["timing_steps"]
    assert steps == sorted(set(steps)) and steps[-1] == 4000  # resumed each time, never restarted
    assert r["nodes"][r["gid"]] != r["worker"]
    # poil status read storage while no driver ran: the group started, on the head.
    line = next(x for x in r["status"].splitlines() if x.startswith("| started "))
    assert f"| {driver_killed['step']} / 4000, last logged " in line
    assert f", on {socket.gethostname()} (node {driver_killed['node'][:8]}) |" in line
    # Every row once, with the numbers of the local executor's uninterrupted run.
    local = {_key(row): row["value"] for row in r["local_rows"]}
    remote = [(_key(row), row["value"]) for row in r["ray_rows"]]
    assert len(remote) == len(dict(remote)) == len(local)
    assert dict(remote) == local


def test_a_cluster_without_the_cpus_or_gpus_a_task_asks_for_is_refused(monkeypatch):
    import ray

    from poil.reproduce.cluster import ClusterError, connect

    nodes = [
        {"Alive": True, "Resources": {"CPU": 4.0}},
        {"Alive": True, "Resources": {"CPU": 1.0, "GPU": 1.0}},
        {"Alive": False, "Resources": {"CPU": 8.0, "GPU": 8.0}},  # a lost node counts for nothing
    ]
    monkeypatch.setattr(ray, "is_initialized", lambda: True)
    monkeypatch.setattr(ray, "nodes", lambda: nodes)
    connect("h:1", task_cpus=4)
    connect("h:1", task_cpus=1, task_gpus=0.5)
    with pytest.raises(ClusterError, match=r"^--task-cpus 5: .* CPUs \(its nodes have 4, 1\)$"):
        connect("h:1", task_cpus=5)
    # A GPU on a node without the CPUs the task also asks for does not do.
    with pytest.raises(ClusterError, match=r"^--task-gpus 1: .* GPUs \(its nodes have 0, 1\)$"):
        connect("h:1", task_cpus=2, task_gpus=1)


def test_docs_cluster_md_shows_the_commands_these_tests_run():
    from poil.reproduce.local_cluster import LocalCluster
    from tests.end_to_end.cluster_scenarios import EXPERIMENT, ray_flags

    text = (ROOT / "docs" / "cluster.md").read_text()
    shown = " ".join(text.replace("\\\n", " ").split())  # one line per command, single spaces
    cluster = LocalCluster(port=6390, token="-", temp_dir=Path("/tmp/ray-XXXX"))
    for command in (cluster.head_command(1), cluster.node_command(1)):
        assert " ".join(["ray", *command[1:]]) in shown
    reproduce = ["poil", "reproduce", *EXPERIMENT, *ray_flags(cluster.address)]
    assert " ".join(reproduce) in shown
