"""Scenarios on a real multi-node Ray cluster of this machine (``poil.reproduce.local_cluster``),
run by tests/end_to_end/test_cluster.py as ``unshare -n python
tests/end_to_end/cluster_scenarios.py NAME DIR``:
each writes what it saw to ``DIR/report.json`` for the test to check. The commands are
docs/cluster.md's: ``ray start --head``, ``ray start --address``, ``poil reproduce ... --executor
ray --address ...``, ``poil status ... --storage ...``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from poil import embedded
from poil.reproduce.local_cluster import LocalCluster

POIL = str(Path(sys.executable).with_name("poil"))
EXPERIMENT = ["table1", "--scale", "smoke", "--tasks", "hopper", "--methods", "BC"]
"""Three groups (BC on 1, 2 and 3 demonstrations of Hopper), a few seconds each."""


def ray_flags(address: str) -> list[str]:
    """What sends ``poil reproduce`` to the cluster at ``address``, one core a task, unpinned."""
    return ["--executor", "ray", "--address", address, "--task-cpus", "1", "--no-pin"]


def poil(args: list[str], env: dict[str, str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run([POIL, *args], env=env, capture_output=True, text=True, **kw)


def store_rows(results: Path) -> list[dict]:
    import csv

    with open(results / "table1" / "smoke" / "results.csv") as f:
        return list(csv.DictReader(f))


def run_nodes(work: Path) -> dict[str, str | None]:
    """Each group's run directory in ``work`` -> the Ray node id that trained it."""
    out = {}
    for d in sorted((work / "smoke").iterdir()):
        node = d / "node.json"
        out[d.name] = json.loads(node.read_text())["node_id"] if node.exists() else None
    return out


def common(base: Path, name: str) -> list[str]:
    return [
        "--experts",
        str(base / "experts"),
        "--data-root",
        str(base / "minari"),
        "--work",
        str(base / name / "work"),
        "--results",
        str(base / name / "results"),
        "--no-progress",
    ]


def prepare(base: Path) -> None:
    experts = base / "experts" / "mujoco"
    experts.mkdir(parents=True, exist_ok=True)
    shutil.copy(embedded.expert_path("hopper"), experts / "hopper.npz")


def sees(cluster: LocalCluster, node_id: str, path: Path) -> bool:
    """Whether a task on ``node_id`` sees ``path`` (a worker node must not see the driver's)."""
    probe = (
        "import os, sys, ray\n"
        "from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy as A\n"
        "ray.init(address=sys.argv[1], logging_level='ERROR')\n"
        "f = ray.remote(num_cpus=0)(lambda p: os.path.exists(p))\n"
        "on = A(sys.argv[2], soft=False)\n"
        "print(ray.get(f.options(scheduling_strategy=on).remote(sys.argv[3])))"
    )
    argv = [sys.executable, "-c", probe, cluster.address, node_id, str(path)]
    out = subprocess.run(argv, env=cluster.environ(), capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1] == "True"


def node_ids(cluster: LocalCluster) -> list[str]:
    probe = (
        "import sys, ray; ray.init(address=sys.argv[1], logging_level='ERROR'); "
        "print(' '.join(n['NodeID'] for n in ray.nodes() if n['Alive'] and not "
        "n['Resources'].get('node:__internal_head__')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe, cluster.address],
        env=cluster.environ(),
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.split()


def no_shared_disk(base: Path) -> dict:
    """The same groups by the local executor and on a head + worker-node cluster whose worker
    sees none of the driver's folders; then the bad inputs a cluster is needed for."""
    prepare(base)
    env = {**os.environ, "POIL_CPU_DEVICES": "1"}
    local = poil(["reproduce", *EXPERIMENT, *common(base, "local")], env)
    report: dict = {"local_rc": local.returncode, "local_err": local.stderr[-3000:]}
    with LocalCluster() as cluster:
        # One core each, as two one-core machines: a task pins itself to its node's first core.
        cluster.start_head(cpus=1, cores="0")
        cluster.add_node(cpus=1, hide=[Path("/tmp")], cores="1")
        (worker,) = node_ids(cluster)
        report["worker_sees_driver_folders"] = sees(cluster, worker, base)
        ray_args = [*EXPERIMENT, *ray_flags(cluster.address)]
        t0 = time.monotonic()
        remote = poil(["reproduce", *ray_args, *common(base, "ray")], cluster.environ())
        report.update(
            ray_rc=remote.returncode,
            ray_err=remote.stderr[-3000:],
            ray_s=time.monotonic() - t0,
            worker=worker,
        )
        if remote.returncode == 0:
            report["nodes"] = run_nodes(base / "ray" / "work")
            report["ray_rows"] = store_rows(base / "ray" / "results")
        if local.returncode == 0:
            report["local_rows"] = store_rows(base / "local" / "results")
        wrong = {**cluster.environ(), "RAY_AUTH_TOKEN": "0" * 32}
        bad = {
            "token": poil(["reproduce", *ray_args, *common(base, "bad")], wrong),
            "cpus": poil(
                [
                    "reproduce",
                    *EXPERIMENT,
                    "--executor",
                    "ray",
                    "--address",
                    cluster.address,
                    "--task-cpus",
                    "2",
                    *common(base, "bad"),
                ],
                cluster.environ(),
            ),
        }
        report["bad"] = {k: [p.returncode, p.stderr.strip()] for k, p in bad.items()}
        report["bad_left_work"] = (base / "bad" / "work").exists()
    return report


DRIVER = [sys.executable, str(Path(__file__).with_name("cluster_driver.py"))]
"""``poil`` with groups long enough to kill a node between two of their checkpoints."""
S3_ENV = {
    "AWS_ACCESS_KEY_ID": "testing",
    "AWS_SECRET_ACCESS_KEY": "testing",
    "AWS_DEFAULT_REGION": "us-east-1",
    "AWS_ENDPOINT_URL": "http://127.0.0.1:5055",
}
STORAGE = "s3://poil-runs/reproduce"


def wait_for(what: str, check, driver: subprocess.Popen, timeout_s: float = 300.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if (found := check()) is not None:
            return found
        if driver.poll() is not None:
            raise RuntimeError(f"the driver ended (rc {driver.returncode}) before: {what}")
        time.sleep(0.2)
    raise TimeoutError(f"not seen in {timeout_s:.0f} s: {what}")


def in_storage(storage, gid: str) -> dict:
    """What storage holds of a group: its files, node and last logged step."""
    from poil.reproduce.status import last_step
    from poil.reproduce.storage import NODE_FILE

    names = storage._names(storage.path("smoke", gid))
    out = {"names": names, "node": None, "step": 0}
    view = Path(f"/tmp/poil-view-{gid}")
    storage.status_view("smoke", [gid], view)
    if (view / "smoke" / gid / NODE_FILE).exists():
        out["node"] = json.loads((view / "smoke" / gid / NODE_FILE).read_text())["node_id"]
        out["step"] = last_step(view / "smoke" / gid)
    shutil.rmtree(view, ignore_errors=True)
    return out


def s3_kill(base: Path) -> dict:
    """S3 storage on a moto server; the worker node killed (SIGKILL) mid-group, the group
    finishing on the head from its last checkpoint in storage; the driver killed while it runs
    there and started again. Against the local executor's uninterrupted run."""
    import boto3
    from moto.server import ThreadedMotoServer

    from poil.reproduce.experiments import get_experiment, groups
    from poil.reproduce.storage import StorageSpec
    from poil.reproduce.work import group_id

    prepare(base)
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=5055, verbose=False)
    server.start()
    os.environ.update(S3_ENV)
    boto3.client("s3").create_bucket(Bucket="poil-runs")
    storage = StorageSpec(STORAGE).open()
    env = {**os.environ, "POIL_CPU_DEVICES": "1"}
    local = subprocess.run(
        [*DRIVER, "reproduce", *EXPERIMENT, *common(base, "local")],
        env=env,
        capture_output=True,
        text=True,
    )
    report: dict = {"local_rc": local.returncode, "local_err": local.stderr[-3000:]}
    with LocalCluster(env=S3_ENV) as cluster:
        cluster.start_head(cpus=1, cores="0")
        node = cluster.add_node(cpus=1, hide=[Path("/tmp")], cores="1")
        (worker,) = node_ids(cluster)
        args = [
            *DRIVER,
            "reproduce",
            *EXPERIMENT,
            *ray_flags(cluster.address),
            "--storage",
            STORAGE,
            *common(base, "ray"),
        ]
        log = open(base / "driver1.log", "w")  # noqa: SIM115
        first = subprocess.Popen(args, env=cluster.environ(), stdout=log, stderr=log)
        gids = [
            group_id(g)
            for g in groups(get_experiment("table1").cells)
            if g.cells[0].task == "hopper" and g.cells[0].algo == "bc" and g.cells[0].traj in (1, 2)
        ]

        def on_worker_mid_group():
            for gid in gids:
                seen = in_storage(storage, gid)
                names = seen["names"]
                mid_group = "checkpoint.npz" in names and "summary.json" not in names
                if seen["node"] == worker and mid_group and seen["step"] >= 500:
                    return gid, seen
            return None

        gid, seen = wait_for("a group checkpointed on the worker node", on_worker_mid_group, first)
        node.kill()
        report.update(worker=worker, gid=gid, killed_at=seen)

        def moved_on():
            now = in_storage(storage, gid)
            moved = now["node"] not in (None, worker) and now["step"] > seen["step"]
            return now if moved and "summary.json" not in now["names"] else None

        report["moved"] = wait_for("the group resumed on the head", moved_on, first)
        first.kill()  # the driver dies too, mid-group: Ray ends its tasks
        first.wait()
        report["driver_killed_at"] = in_storage(storage, gid)
        status = subprocess.run(
            [
                *DRIVER,
                "status",
                "table1",
                "--scale",
                "smoke",
                "--storage",
                STORAGE,
                *common(base, "ray")[4:8],
            ],
            env=env,
            capture_output=True,
            text=True,
        )
        report.update(status=status.stdout, status_err=status.stderr[-2000:])
        second = subprocess.run(args, env=cluster.environ(), capture_output=True, text=True)
        report.update(
            ray_rc=second.returncode,
            ray_err=second.stderr[-3000:],
            driver1=(base / "driver1.log").read_text()[-3000:],
        )
    if second.returncode == 0:
        report["ray_rows"] = store_rows(base / "ray" / "results")
        report["nodes"] = run_nodes(base / "ray" / "work")
        timing = base / "ray" / "work" / "smoke" / gid / "timing.jsonl"
        lines = [json.loads(x) for x in timing.read_text().splitlines()]
        report["timing_steps"] = [x["step"] for x in lines if "step" in x]
    if local.returncode == 0:
        report["local_rows"] = store_rows(base / "local" / "results")
    server.stop()
    return report


SCENARIOS = {"no_shared_disk": no_shared_disk, "s3_kill": s3_kill}

if __name__ == "__main__":
    name, base = sys.argv[1], Path(sys.argv[2])
    try:
        result = SCENARIOS[name](base)
    except BaseException:
        for log in sorted(base.glob("driver*.log")):  # what the drivers said, for the test
            print(f"--- {log.name}:", log.read_text()[-3000:], file=sys.stderr)
        raise
    (base / "report.json").write_text(json.dumps(result, indent=1))
