"""Scenarios on a real multi-node Ray cluster of this machine (``poil.reproduce.local_cluster``),
run by tests/test_cluster.py as ``unshare -n python tests/cluster_scenarios.py NAME DIR``:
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
    return ["--experts", str(base / "experts"), "--data-root", str(base / "minari"),
            "--work", str(base / name / "work"), "--results", str(base / name / "results"),
            "--no-progress"]  # fmt: skip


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
    probe = ("import sys, ray; ray.init(address=sys.argv[1], logging_level='ERROR'); "
             "print(' '.join(n['NodeID'] for n in ray.nodes() if n['Alive'] and not "
             "n['Resources'].get('node:__internal_head__')))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", probe, cluster.address], env=cluster.environ(),
                         capture_output=True, text=True, check=True)  # fmt: skip
    return out.stdout.split()


def no_shared_disk(base: Path) -> dict:
    """The same groups by the local executor and on a head + worker-node cluster whose worker
    sees none of the driver's folders; then the bad inputs a cluster is needed for."""
    prepare(base)
    env = {**os.environ, "POIL_CPU_DEVICES": "1"}
    local = poil(["reproduce", *EXPERIMENT, *common(base, "local")], env)
    report: dict = {"local_rc": local.returncode, "local_err": local.stderr[-3000:]}
    with LocalCluster() as cluster:
        cluster.start_head(cpus=1)
        cluster.add_node(cpus=1, hide=[Path("/tmp")])
        (worker,) = node_ids(cluster)
        report["worker_sees_driver_folders"] = sees(cluster, worker, base)
        ray_args = [*EXPERIMENT, "--executor", "ray", "--address", cluster.address,
                    "--task-cpus", "1", "--no-pin"]  # fmt: skip
        t0 = time.monotonic()
        remote = poil(["reproduce", *ray_args, *common(base, "ray")], cluster.environ())
        report.update(ray_rc=remote.returncode, ray_err=remote.stderr[-3000:],
                      ray_s=time.monotonic() - t0, worker=worker)  # fmt: skip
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
            ),  # fmt: skip
        }
        report["bad"] = {k: [p.returncode, p.stderr.strip()] for k, p in bad.items()}
        report["bad_left_work"] = (base / "bad" / "work").exists()
    return report


SCENARIOS = {"no_shared_disk": no_shared_disk}

if __name__ == "__main__":
    name, base = sys.argv[1], Path(sys.argv[2])
    result = SCENARIOS[name](base)
    (base / "report.json").write_text(json.dumps(result, indent=1))
