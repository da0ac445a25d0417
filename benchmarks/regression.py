"""The speed regression check: `poil bench`'s training, evaluation, collection and start-up
figures against the ones recorded in benchmarks/regression_baseline.json (the figures
benchmarks/RESULTS.md quotes), failing on a fall of more than 15%.

Every figure compared is a ratio measured within one `poil bench` run (evaluation against the
plain `env.step` loop, collection against bare `env.step` on the same episodes, training
against the float32 matmul roofline), so what the machine is doing at the time cancels; start-up
is a time, compared as one. Run it alone on the machine (nothing else heavy), before a stop whose
change touches envs/, evaluate/, data/collect* or train/:

    python benchmarks/regression.py              # compare; exit 1 on a fall of > 15%
    python benchmarks/regression.py --record     # write this run's figures as the baseline

``POIL_EXPERTS``, when set, gives the collection figure its door expert (as `poil bench`); the
baseline was recorded with it, and a collection on another task is not compared.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

BASELINE = Path(__file__).with_name("regression_baseline.json")
TOLERANCE = 0.15
"""The fall, as a fraction of the recorded figure, that fails the check."""

# figure name -> (what it is, higher is better)
FIGURES = {
    "eval_vs_plain_loop": ("evaluation env-steps/s over the plain env.step loop's", True),
    "collect_vs_bare": ("collection steps/s over bare env.step on the same episodes", True),
    "roofline_fraction": ("training FLOP/s over the float32 matmul roofline", True),
    "help_s": ("`poil --help` wall seconds", False),
}


EVAL_REPEATS = 2
"""Evaluation figures measured beside the bench's own, the median of all taken: the plain loop
it is held to varies by more than the tolerance from one measurement to the next (2.87 and
4.07 in two quiet bench runs one after the other)."""

EVAL_SNIPPET = (
    "import json; from poil.bench import eval_throughput as e; r = e(); "
    "print(json.dumps(r['eval_env_steps_per_s'] / r['eval_plain_loop_env_steps_per_s']))"
)


def eval_ratio(bench: dict) -> float:
    ratios = [bench["eval_env_steps_per_s"] / bench["eval_plain_loop_env_steps_per_s"]]
    for _ in range(EVAL_REPEATS):
        done = subprocess.run(
            [sys.executable, "-c", EVAL_SNIPPET], capture_output=True, text=True, check=True
        )
        ratios.append(float(done.stdout.strip().splitlines()[-1]))
    return float(statistics.median(ratios))


def figures(bench: dict, eval_vs_plain_loop: float) -> dict[str, float]:
    return {
        "eval_vs_plain_loop": eval_vs_plain_loop,
        "collect_vs_bare": bench["collect_vs_bare"],
        "roofline_fraction": bench["roofline_fraction"],
        "help_s": bench["help_s"],
    }


def falls(now: dict[str, float], recorded: dict[str, float]) -> list[str]:
    """One line per figure that fell by more than ``TOLERANCE`` of its recorded value."""
    out = []
    for name, (what, higher) in FIGURES.items():
        if name not in recorded:
            continue
        was, is_ = recorded[name], now[name]
        fall = (was - is_) / was if higher else (is_ - was) / was
        if fall > TOLERANCE:
            out.append(f"{name} ({what}): {is_:.3g} against {was:.3g} recorded, {fall:.0%} worse")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", action="store_true", help="write this run as the baseline")
    args = parser.parse_args()
    done = subprocess.run(
        [sys.executable, "-m", "poil.cli", "bench", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    bench = json.loads(done.stdout.strip().splitlines()[-1])
    now = figures(bench, eval_ratio(bench))
    for name, value in now.items():
        print(f"{name}: {value:.4g}  ({FIGURES[name][0]})")
    if args.record:
        BASELINE.write_text(json.dumps({"figures": now, "bench": bench}, indent=1) + "\n")
        print(f"recorded in {BASELINE}")
        return 0
    baseline = json.loads(BASELINE.read_text())
    recorded = dict(baseline["figures"])
    if (was := baseline["bench"]["collect_task"]) != bench["collect_task"]:
        # Another task's collection is another ratio: not compared (POIL_EXPERTS names door's).
        print(
            f"collect_vs_bare not compared: recorded on {was}, measured on {bench['collect_task']}"
        )
        recorded.pop("collect_vs_bare")
    bad = falls(now, recorded)
    for line in bad:
        print(f"FELL: {line}")
    print(f"{len(FIGURES) - len(bad)} of {len(FIGURES)} figures within {TOLERANCE:.0%}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
