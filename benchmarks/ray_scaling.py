"""How ``poil reproduce --executor ray`` scales with nodes: the same list of groups on a cluster of
one one-CPU node, then of two (the second node in a mount namespace of its own, sharing no disk
with the driver), each on a fresh work directory; throughput in member-steps per second of wall
time, from the first group submitted to the last one back in ``--work``. Each node is a
one-core machine (``taskset``), its tasks pinned with one XLA thread (``--pin``). Also what one
group moves through Ray's object store (its dataset, once per node, and its run directory back).

Needs root (``poil.reproduce.local_cluster``), and both cores idle: stop the queue first.

    python benchmarks/ray_scaling.py [--groups 4] [--steps 20000] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from poil import embedded
from poil.io import pack_dir
from poil.reproduce import experiments as ex
from poil.reproduce.local_cluster import LocalCluster, private_network_command, why_unavailable

NAME = "scaling"


def register(groups: int, steps: int) -> ex.Scale:
    """``groups`` BC groups on Hopper (trajectory 1, 2, ... of one dataset), equal in length."""
    data = ex.DataSpec("mujoco/hopper.npz", "hopper", groups, "mean")
    cells = tuple(ex.Cell(NAME, "BC", "bc", "hopper", data, traj=t) for t in range(1, groups + 1))
    ex.EXPERIMENTS[NAME] = ex.Experiment(NAME, "-", "Ray scaling", cells)
    scale = ex.Scale("smoke", steps, 1, steps // 2, steps // 2, steps // 2, 1)
    ex.SCALES["smoke"] = scale
    return scale


def measure(nodes: int, base: Path, args: argparse.Namespace, token: str) -> dict:
    from poil.reproduce.data import ensure_data
    from poil.reproduce.runner import reproduce

    scale = register(args.groups, args.steps)
    dataset = ensure_data(ex.EXPERIMENTS[NAME].cells[0], scale, base / "experts", base / "minari")
    # One token for both clusters: a process's Ray client reads its token once.
    with LocalCluster(port=6390 + nodes, token=token) as cluster:
        # Node i is a one-core machine (core i), its tasks pinned there with one XLA thread,
        # as the queue runs them; the driver is free to use any core.
        cluster.start_head(cpus=1, cores="0")
        for i in range(1, nodes):
            cluster.add_node(cpus=1, hide=[Path("/tmp")], cores=str(i))
        os.environ.update({k: v for k, v in cluster.environ().items() if k.startswith("RAY_")})
        import ray

        work = base / f"work-{nodes}"
        t0 = time.perf_counter()
        reproduce(
            NAME,
            "smoke",
            experts=base / "experts",
            work=work,
            results=base / f"results-{nodes}",
            data_root=base / "minari",
            executor="ray",
            address=cluster.address,
            task_cpus=1,
            pin=True,
            progress=False,
        )
        wall = time.perf_counter() - t0
        ray.shutdown()
    run_dirs = sorted((work / "smoke").iterdir())
    return {
        "nodes": nodes,
        "groups": args.groups,
        "steps": args.steps,
        "wall_s": round(wall, 1),
        "member_steps_per_s": round(args.groups * args.steps / wall, 1),
        "dataset_mb": round(len(pack_dir(Path(dataset))) / 1e6, 2),
        "run_dir_mb": round(sum(len(pack_dir(d)) for d in run_dirs) / len(run_dirs) / 1e6, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--groups", type=int, default=4)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if not args.inside:  # the cluster needs a network namespace of its own
        if (why := why_unavailable()) is not None:
            raise SystemExit(f"ray_scaling: {why}")
        argv = [sys.executable, __file__, *sys.argv[1:], "--inside"]
        raise SystemExit(subprocess.run(private_network_command(argv)).returncode)
    base = Path(tempfile.mkdtemp(prefix="poil-scaling-"))
    try:
        (base / "experts" / "mujoco").mkdir(parents=True)
        shutil.copy(embedded.expert_path("hopper"), base / "experts" / "mujoco" / "hopper.npz")
        token = secrets.token_hex(16)
        rows = [measure(n, base, args, token) for n in (1, 2)]
    finally:
        shutil.rmtree(base, ignore_errors=True)
    one, two = (r["member_steps_per_s"] for r in rows)
    result = {"runs": rows, "speedup": round(two / one, 3), "efficiency": round(two / one / 2, 3)}
    text = json.dumps(result, indent=1)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
