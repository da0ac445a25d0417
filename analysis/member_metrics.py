"""A finished run's training metrics beside its members' returns: for each member (seed ×
hyper-parameters), the mean of each logged scalar over the last ``--window`` logged steps and
the member's last-10 return, as one markdown table.

    python analysis/member_metrics.py RUN_DIR [--window 10] [--keys logp_expert log_std]

What a seed's or a setting's return goes with in training (how tightly it fits the
demonstrations, where its σ went) without training anything again. RUN_DIR is a `poil train`
output or a group of `poil reproduce` (its store's `provenance.json` names each group's
`run_dir`, under `poil reproduce --work`); it needs `metrics.jsonl` and `summary.json`.
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict
from pathlib import Path

from poil.training.run_dir import RunDir


def member_table(run_dir: Path, window: int, keys: list[str] | None) -> list[str]:
    """Markdown rows: seed, hyper-parameters, each metric's mean over the last ``window``
    logged steps, last-k return (of the last up to 10 evaluations); one row per member in the
    run's order."""
    run = RunDir(run_dir)
    metrics_path = run.metrics_path
    if not run.is_finished():
        raise SystemExit(f"{run.summary_path}: file not found (a finished run's output)")
    if not metrics_path.is_file():
        raise SystemExit(f"{metrics_path}: file not found (a finished run's output)")
    members = run.read_summary()["members"]
    logged: dict[int, dict[int, dict[str, float]]] = defaultdict(dict)
    for n, line in enumerate(metrics_path.read_text().splitlines(), 1):
        try:
            row = json.loads(line)
        except ValueError as e:
            raise SystemExit(f"{metrics_path}: line {n}: expected JSON ({e})") from e
        logged[row["member"]][row["step"]] = row
    names = keys or sorted(
        {k for by_step in logged.values() for r in by_step.values() for k in r} - {"step", "member"}
    )
    hp_names = sorted({k for m in members for k in m["hparams"]})
    head = ["member", "seed", *hp_names, *names, "last_k_return"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in members:
        by_step = logged.get(m["member"], {})
        last = [by_step[s] for s in sorted(by_step)[-window:]]
        cells = [
            f"{statistics.fmean(r[k] for r in last):.3g}"
            if last and all(k in r for r in last)
            else "—"
            for k in names
        ]
        hps = [f"{m['hparams'][k]:g}" if k in m["hparams"] else "—" for k in hp_names]
        lines.append(
            f"| {m['member']} | {m['seed']} | "
            + " | ".join([*hps, *cells])
            + f" | {m['last_k_return']:.1f} |"
        )
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("run_dirs", type=Path, nargs="+")
    p.add_argument("--window", type=int, default=10, help="logged steps averaged (the last)")
    p.add_argument("--keys", nargs="+", help="the metrics to show (default: every one)")
    a = p.parse_args()
    if a.window < 1:
        p.error(f"--window: expected >= 1, got {a.window}")
    for run_dir in a.run_dirs:
        print(f"{run_dir}:\n")
        print("\n".join(member_table(run_dir, a.window, a.keys)) + "\n")


if __name__ == "__main__":
    main()
