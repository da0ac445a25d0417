"""How long Table 1 at full scale would take on this machine, from rates measured here.

Each of Table 1's groups (``poil reproduce table1 --scale full``: 9 slices, one group per method,
POIL's two settings together) is one program of its members; its time is its training updates
at the rate measured for its algorithm and member count (``poil.bench.train_throughput``, the
bench's POIL shapes: obs 17, act 6, batch 256, 2x256) plus its evaluations at the evaluator's
measured rate for that many members (HalfCheetah, every episode its full 1000 steps: an upper
bound where Hopper and Walker2d fall). Groups run one after another, as on one GPU.

    python scripts/table1_estimate.py [--chunk 1000] [--out FILE]

Prints one JSON object: the rates, each group's estimate and the total in hours.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

from poil.bench import device_info, eval_throughput, train_throughput
from poil.evaluate.rollout import evaluation_steps
from poil.reproduce.experiments import get_experiment, groups
from poil.reproduce.model import SCALES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chunk", type=int, default=1000, help="updates per timed chunk")
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    args = parser.parse_args()

    t0 = time.perf_counter()
    scale = SCALES["full"]
    evaluations = len(
        evaluation_steps(
            scale.steps, scale.eval_every, scale.eval_dense_every, scale.eval_dense_window
        )
    )
    kinds = Counter(
        (g.cells[0].algo, len(g.cells) * scale.seeds)
        for g in groups(get_experiment("table1").cells)
    )
    train_rates = {
        f"{algo} x{members}": train_throughput(members, chunk=args.chunk, algo=algo)[
            "steps_per_s_per_member"
        ]
        for algo, members in kinds
    }
    eval_rates = {
        m: eval_throughput(members=m, episodes=scale.eval_episodes)["eval_env_steps_per_s"]
        for m in sorted({members for _, members in kinds})
    }
    per_group = {}
    for (algo, members), count in kinds.items():
        train_s = scale.steps / train_rates[f"{algo} x{members}"]
        eval_s = evaluations * scale.eval_episodes * members * 1000 / eval_rates[members]
        per_group[f"{algo} x{members}"] = {
            "groups": count,
            "train_s": train_s,
            "eval_s": eval_s,
        }
    total_s = sum(g["groups"] * (g["train_s"] + g["eval_s"]) for g in per_group.values())
    out = {
        **device_info(),
        "groups": sum(kinds.values()),
        "steps": scale.steps,
        "evaluations": evaluations,
        "train_steps_per_s_per_member": train_rates,
        "eval_env_steps_per_s": {str(m): r for m, r in eval_rates.items()},
        "per_group": per_group,
        "table1_full_hours": total_s / 3600,
        "measured_in_s": time.perf_counter() - t0,
    }
    text = json.dumps(out)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
