"""Learning curves of a results store as text: each method's evaluation return, the mean over
seeds, at the steps asked for, with the curve's maximum and where it falls.

    python analysis/curves.py EXPERIMENT:SCALE [--task T] [--steps 10000 50000 100000]
                              [--results results]

One markdown row per method and demonstration selection (``traj1``, ``demos5000``...).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from poil.reproduce.render import learning_curves
from poil.reproduce.store import read_store, store_path


def curve_rows(rows: list[dict], task: str | None, steps: list[int]) -> list[str]:
    """Markdown rows (task, method, selection, the return at each of ``steps``, the maximum)."""
    curves = learning_curves([r for r in rows if task is None or r["task"] == task])
    head = ["task", "method", "data", *(f"{s}" for s in steps), "max (step)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    flat = {
        (t, m, sel): by_step
        for (t, sel), by_method in curves.items()
        for m, by_step in by_method.items()
    }
    for (t, method, selection), by_step in sorted(flat.items()):
        mean = {s: statistics.fmean(v) for s, v in by_step.items()}
        at = [f"{mean[s]:.1f}" if s in mean else "—" for s in steps]
        top = max(mean, key=mean.__getitem__)
        lines.append(
            f"| {t} | {method} | {selection} | {' | '.join(at)} | {mean[top]:.1f} ({top}) |"
        )
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("store", help="EXPERIMENT:SCALE, e.g. table1_reading:full")
    p.add_argument("--task")
    p.add_argument("--steps", type=int, nargs="+", default=[10_000, 50_000, 100_000])
    p.add_argument("--results", type=Path, default=Path("results"))
    a = p.parse_args()
    experiment, _, scale = a.store.partition(":")
    path = store_path(a.results, experiment, scale or "full")
    if not path.is_file():
        p.error(f"{path}: no results store (`poil reproduce {experiment}` writes it)")
    print("\n".join(curve_rows(read_store(path), a.task, a.steps)))


if __name__ == "__main__":
    main()
