"""Every registered algorithm on one protocol: Hopper from one demonstration, door from 100.

    python benchmarks/baselines.py --hopper DATASET --door DATASET --runs DIR [--only a,b]
        [--tasks hopper,door] [--table benchmarks/BASELINES.md]

Each (method, task) is one ``poil train`` run (3 seeds as members of one program) in
``DIR/<task>/<method>``; runs resume, so the script can be killed and rerun at any point and
finishes what is missing. Hopper: traj 1, 100k steps, beta 0.2 for POIL and DPO; door: the first
100 demonstrations, 20k steps, beta 1 (the paper's Adroit setting). POIL appears twice
(lambda 0 and 1, the paper's two rows). The table is rewritten after every run from the run
directories: last-10 return and normalised score (mean +- std over seeds) and the wall time
(training + evaluation, summed from the run's timings:
``poil.training.run_dir.RunDir.wall_seconds``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from poil.algos import REGISTRY
from poil.devices import configure_cpu
from poil.io import atomic_write_text
from poil.training.run import TrainConfig, train
from poil.training.run_dir import RunDir

TASKS = {
    "hopper": {"selection": {"traj": 1}, "steps": 100_000, "beta": 0.2, "label": "Hopper, traj 1"},
    "door": {"selection": {"demos": 100}, "steps": 20_000, "beta": 1.0, "label": "door, 100 demos"},
}
# POIL and DPO take the paper's beta for the task; the other preference losses keep their own
# defaults (their beta scales a different quantity: see poil.algos.preference).
PAPER_BETA = {"poil", "dpo"}


def methods() -> list[tuple[str, str, dict]]:
    """(label, algorithm, hyper-parameter overrides): every registered algorithm once, POIL
    twice."""
    out = [
        ("poil_lam0", "poil", {"bc_weight": (0.0,)}),
        ("poil_lam1", "poil", {"bc_weight": (1.0,)}),
    ]
    out += [(name, name, {}) for name in sorted(REGISTRY) if name != "poil"]
    return out


def table(runs: Path, tasks: list[str]) -> str:
    lines = [
        "| method | " + " | ".join(TASKS[t]["label"] for t in tasks) + " |",
        "|---|" + "---|" * len(tasks),
    ]
    for label, _, _ in methods():
        cells = []
        for task in tasks:
            run_dir = runs / task / label
            run = RunDir(run_dir)
            if not run.is_finished():
                cells.append("not run" if not run_dir.exists() else "unfinished")
                continue
            g = run.read_summary()["groups"][0]
            r, s = g["last_k_return"], g.get("last_k_score")
            wall = run.wall_seconds()
            cell = f"{r['mean']:.1f} ± {r['std']:.1f}"
            if s:
                cell += f" ({s['mean']:.1f} ± {s['std']:.1f})"
            if wall is not None:
                cell += f", {wall / 60:.1f} min"
            cells.append(cell)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    configure_cpu()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--hopper", help="dataset for hopper (e.g. a collected Minari directory)")
    p.add_argument("--door", help="dataset for door (at least 100 demonstrations)")
    p.add_argument("--runs", required=True, type=Path)
    p.add_argument("--only", default="", help="comma-separated method labels (default: all)")
    p.add_argument("--tasks", default="hopper,door")
    p.add_argument("--table", type=Path, default=None, help="markdown file to (re)write")
    p.add_argument("--seeds", type=int, default=3)
    args = p.parse_args()
    tasks = [t for t in args.tasks.split(",") if t]
    only = {m for m in args.only.split(",") if m}
    for task in tasks:
        dataset = getattr(args, task)
        if not dataset:
            raise SystemExit(f"--{task}: a dataset is required to run task {task}")
        spec = TASKS[task]
        for label, algo, hparams in methods():
            if only and label not in only:
                continue
            extra = dict(hparams)
            if algo in PAPER_BETA:
                extra["beta"] = (spec["beta"],)
            cfg = TrainConfig.build(
                algo=algo,
                task=task,
                dataset=dataset,
                steps=spec["steps"],
                seeds=args.seeds,
                **spec["selection"],
                **extra,
            )
            t0 = time.perf_counter()
            summary = train(cfg, args.runs / task / label, resume=True, progress=False)
            g = summary["groups"][0]["last_k_return"]
            print(
                f"{task} {label}: {g['mean']:.1f} ± {g['std']:.1f} "
                f"({time.perf_counter() - t0:.0f} s this call)",
                flush=True,
            )
            if args.table:
                atomic_write_text(args.table, table(args.runs, tasks) + "\n")
    print(table(args.runs, tasks))


if __name__ == "__main__":
    main()
